"""OfficeWorld: the classic office domain of the reward-machine literature (Toro Icarte et al.).

Description
-----------
A deterministic 12 x 9 grid (x = 0..11 to the right, y = 0..8 upward, origin bottom-left)
made of twelve 3 x 3 rooms in four columns (x 0-2, 3-5, 6-8, 9-11) and three rows
(y 0-2, 3-5, 6-8). Every room border and the outer boundary is a wall, pierced by openings:

* east-west between neighbouring rooms only in the bottom and top room rows, at y = 1 and
  y = 7 (between x 2|3, 5|6 and 8|9); the middle room row has no east-west openings;
* between the middle and top room rows (y 5|6) at x = 1, 4, 7 and 10;
* between the bottom and middle room rows (y 2|3) only at x = 1 and x = 10.

The agent starts at (2, 1). ``OfficeWorld().render()`` with ``render_mode="ansi"`` draws the
map below (``@`` is the agent, ``|`` and ``-`` are walls, a blank between cells an opening),
then the agent's cell and a legend from the letters to the event names that formulas use
(``a=A ... f=COFFEE g=OFFICE n=DECORATION``); ``render_mode="rgb_array"`` draws the same map
with a coloured tile per object and the same legend under it::

    +-+-+-+-+-+-+-+-+-+-+-+-+   y=8
    |. . .|. . .|. . .|. . .|
    + + + + + + + + + + + + +
    |. b . . n . . n . . c .|   y=7
    + + + + + + + + + + + + +
    |. . .|f . .|. . .|. . .|   y=6
    +-+ +-+-+ +-+-+ +-+-+ +-+
    |. . .|. . .|. . .|. . .|   y=5
    + + + + + + + + + + + + +
    |. n .|. g .|. e .|. n .|   y=4
    + + + + + + + + + + + + +
    |. . .|. . .|. . .|. . .|   y=3
    +-+ +-+-+-+-+-+-+-+-+ +-+
    |. . .|. . .|. . f|. . .|   y=2
    + + + + + + + + + + + + +
    |. a @ . n . . n . . d .|   y=1
    + + + + + + + + + + + + +
    |. . .|. . .|. . .|. . .|   y=0
    +-+-+-+-+-+-+-+-+-+-+-+-+

Actions
-------
``Discrete(4)``, see :class:`OfficeAction`: 0 = up (y + 1), 1 = right (x + 1),
2 = down (y - 1), 3 = left (x - 1). Moves are deterministic; a move into a wall leaves the
agent where it is.

Observation
-----------
The agent's cell as an integer vector ``(x, y)``: ``Box(low=(0, 0), high=(11, 8),
dtype=int64)``. For exact (tabular) solvers the world also exposes its model: ``n_states``
(108), ``n_actions`` (4), ``obs_to_index`` / ``index_to_obs`` (index = ``y * 12 + x``),
``transition_probabilities(i, a)`` and ``initial_state_distribution()``.

``reset(seed=..., options=...)`` accepts the usual Gymnasium arguments. The dynamics use no
randomness; the only option is ``{"start": (x, y)}`` to start from another cell (default
(2, 1); ``initial_state_distribution`` always describes the default).

Events
------
The label of a step is the object on the agent's cell *after* the move (no event on an
empty cell). A label holds while the agent stays on an object: bumping a wall while standing
on one fires it again. :class:`OfficeEvent` names the objects readably; the literature's
letters are kept as glyphs in the drawings:

============== ====== =================================================
event          letter cells
============== ====== =================================================
``A``          a      (1, 1): corner mark, bottom left
``B``          b      (1, 7): corner mark, top left
``C``          c      (10, 7): corner mark, top right
``D``          d      (10, 1): corner mark, bottom right
``MAIL``       e      (7, 4)
``COFFEE``     f      (8, 2) and (3, 6)
``OFFICE``     g      (4, 4)
``DECORATION`` n      (4, 1), (7, 1), (4, 7), (7, 7), (1, 4), (10, 4)
============== ====== =================================================

:class:`OfficeLF` is the labelling function that emits them.

Tasks
-----
Four reward machines over these events. Every edge also requires ``NOT DECORATION``; touching
a decoration moves the machine to an explicit failure terminal (id :data:`FAILURE`, distinct
from the success terminal :data:`SUCCESS`) with reward 0 -- failing is never paid. The last
edge of each task pays +1, every other edge 0.

* :class:`CoffeeTask` -- deliver coffee: ``COFFEE``, then ``OFFICE``.
* :class:`MailTask` -- deliver mail: ``MAIL``, then ``OFFICE``.
* :class:`CoffeeMailTask` -- ``COFFEE`` and ``MAIL`` in either order, then ``OFFICE``.
* :class:`PatrolTask` -- visit ``A``, ``B``, ``C``, ``D`` in that order.

Termination
-----------
The ground world never terminates on its own (``terminated`` is always False, its reward
always 0); the literature's time limit of 1000 steps is applied by the registered ids. The
cross-product ids terminate when the task machine reaches success or failure and truncate
after 1000 steps.

Registered ids
--------------
:func:`register` (called by ``import gridworlds``) registers :data:`ENV_IDS`:

* ``gridworlds/Office-v0`` -- the bare world, ``TimeLimit`` of 1000 steps;
* ``gridworlds/Office-Coffee-v0``, ``gridworlds/Office-Mail-v0``,
  ``gridworlds/Office-CoffeeMail-v0``, ``gridworlds/Office-Patrol-v0`` -- the cross-product
  of the world with each task (``CrossProduct(OfficeWorld(), Task(), OfficeLF(),
  max_steps=1000)``), built by :func:`make_office_task`.
"""

from enum import Enum, IntEnum
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from crm.automaton import RewardMachine
from crm.crossproduct import CrossProduct
from crm.label import LabellingFunction, event
from gridworlds.core import check_render_mode, draw_text, text_width, warn_no_render_mode

__all__ = [
    "ENV_IDS",
    "FAILURE",
    "SUCCESS",
    "TASKS",
    "CoffeeMailTask",
    "CoffeeTask",
    "MailTask",
    "OfficeAction",
    "OfficeEvent",
    "OfficeLF",
    "OfficeTask",
    "OfficeWorld",
    "PatrolTask",
    "ascii_map",
    "make_office_task",
    "object_at",
    "register",
]

WIDTH = 12
HEIGHT = 9
START = (2, 1)
TIME_LIMIT = 1000


class OfficeAction(IntEnum):
    """The four deterministic moves."""

    UP = 0
    RIGHT = 1
    DOWN = 2
    LEFT = 3


#: (dx, dy) of each action, indexed by the action.
_DELTAS = ((0, 1), (1, 0), (0, -1), (-1, 0))


class OfficeEvent(Enum):
    """Objects of the office; the value is the literature's letter (the glyph in drawings)."""

    A = "a"
    B = "b"
    C = "c"
    D = "d"
    MAIL = "e"
    COFFEE = "f"
    OFFICE = "g"
    DECORATION = "n"


#: cell -> object, exactly the classic layout.
OBJECTS: dict[tuple[int, int], OfficeEvent] = {
    (1, 1): OfficeEvent.A,
    (1, 7): OfficeEvent.B,
    (10, 7): OfficeEvent.C,
    (10, 1): OfficeEvent.D,
    (7, 4): OfficeEvent.MAIL,
    (8, 2): OfficeEvent.COFFEE,
    (3, 6): OfficeEvent.COFFEE,
    (4, 4): OfficeEvent.OFFICE,
    (4, 1): OfficeEvent.DECORATION,
    (7, 1): OfficeEvent.DECORATION,
    (4, 7): OfficeEvent.DECORATION,
    (7, 7): OfficeEvent.DECORATION,
    (1, 4): OfficeEvent.DECORATION,
    (10, 4): OfficeEvent.DECORATION,
}

_ROOM_X_BORDERS = (2, 5, 8)  # a wall between x and x + 1
_ROOM_Y_BORDERS = (2, 5)  # a wall between y and y + 1
_EAST_WEST_OPENINGS_Y = (1, 7)
_NORTH_SOUTH_OPENINGS_X = {2: (1, 10), 5: (1, 4, 7, 10)}


def _build_blocked() -> np.ndarray:
    """``blocked[x, y, a]`` is True when action ``a`` from (x, y) hits a wall."""
    blocked = np.zeros((WIDTH, HEIGHT, 4), dtype=bool)
    blocked[:, HEIGHT - 1, OfficeAction.UP] = True
    blocked[:, 0, OfficeAction.DOWN] = True
    blocked[WIDTH - 1, :, OfficeAction.RIGHT] = True
    blocked[0, :, OfficeAction.LEFT] = True
    for bx in _ROOM_X_BORDERS:
        for y in range(HEIGHT):
            if y not in _EAST_WEST_OPENINGS_Y:
                blocked[bx, y, OfficeAction.RIGHT] = True
                blocked[bx + 1, y, OfficeAction.LEFT] = True
    for by in _ROOM_Y_BORDERS:
        for x in range(WIDTH):
            if x not in _NORTH_SOUTH_OPENINGS_X[by]:
                blocked[x, by, OfficeAction.UP] = True
                blocked[x, by + 1, OfficeAction.DOWN] = True
    blocked.setflags(write=False)
    return blocked


BLOCKED = _build_blocked()


def _build_next_index() -> np.ndarray:
    """``next_index[i, a]``: the state index reached by action ``a`` from index ``i``."""
    table = np.empty((WIDTH * HEIGHT, 4), dtype=np.int64)
    for y in range(HEIGHT):
        for x in range(WIDTH):
            for a, (dx, dy) in enumerate(_DELTAS):
                nx, ny = (x, y) if BLOCKED[x, y, a] else (x + dx, y + dy)
                table[y * WIDTH + x, a] = ny * WIDTH + nx
    table.setflags(write=False)
    return table


_NEXT_INDEX = _build_next_index()


def _cell_of(obs: Any, what: str = "observation") -> tuple[int, int]:
    """Validate a ground observation (integer-valued, on the grid) and return its cell."""
    try:
        arr = np.asarray(obs, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{what} must be an (x, y) pair of numbers, got {obs!r}") from exc
    if arr.shape != (2,):
        raise ValueError(f"{what} must have shape (2,) = (x, y), got shape {arr.shape}: {obs!r}")
    rounded = np.rint(arr)
    if not np.all(np.isfinite(arr)) or not np.allclose(arr, rounded, rtol=0.0, atol=1e-6):
        raise ValueError(f"{what} must hold integer cell coordinates, got {obs!r}")
    x, y = int(rounded[0]), int(rounded[1])
    if not (0 <= x < WIDTH and 0 <= y < HEIGHT):
        raise ValueError(
            f"{what} {(x, y)} is off the grid (x in 0..{WIDTH - 1}, y in 0..{HEIGHT - 1})"
        )
    return x, y


def object_at(cell: Any) -> OfficeEvent | None:
    """The object on ``cell`` (an (x, y) pair or observation), or None on an empty cell."""
    return OBJECTS.get(_cell_of(cell, "cell"))


def ascii_map(agent: tuple[int, int] | None = None) -> str:
    """The office map in the literature's ASCII form; ``agent`` marks a cell with ``@``."""
    lines = []
    for y in range(HEIGHT - 1, -1, -1):
        border = "+"
        for x in range(WIDTH):
            border += ("-" if BLOCKED[x, y, OfficeAction.UP] else " ") + "+"
        lines.append(border)
        row = "|" if BLOCKED[0, y, OfficeAction.LEFT] else " "
        for x in range(WIDTH):
            if agent is not None and (x, y) == tuple(agent):
                glyph = "@"
            else:
                obj = OBJECTS.get((x, y))
                glyph = "." if obj is None else obj.value
            row += glyph + ("|" if BLOCKED[x, y, OfficeAction.RIGHT] else " ")
        lines.append(row)
    bottom = "+"
    for x in range(WIDTH):
        bottom += ("-" if BLOCKED[x, 0, OfficeAction.DOWN] else " ") + "+"
    lines.append(bottom)
    return "\n".join(lines)


# ----------------------------------------------------------------------------- rgb drawing

CELL_PIXELS = 32
_WALL_HALF = 2
_FLOOR = (250, 250, 246)
_GRID = (214, 214, 208)
_WALL = (45, 45, 52)
_AGENT = (0, 0, 0)
_GLYPH_INK = (20, 20, 20)
#: fill colour of each object's tile.
COLOURS: dict[OfficeEvent, tuple[int, int, int]] = {
    OfficeEvent.A: (255, 183, 77),
    OfficeEvent.B: (186, 146, 255),
    OfficeEvent.C: (255, 128, 191),
    OfficeEvent.D: (77, 208, 200),
    OfficeEvent.MAIL: (90, 150, 250),
    OfficeEvent.COFFEE: (176, 118, 66),
    OfficeEvent.OFFICE: (92, 190, 110),
    OfficeEvent.DECORATION: (229, 57, 53),
}
# 5x5 capital letters drawn on the object tiles (the literature's letters).
_FONT = {
    "a": (".###.", "#...#", "#####", "#...#", "#...#"),
    "b": ("####.", "#...#", "####.", "#...#", "####."),
    "c": (".####", "#....", "#....", "#....", ".####"),
    "d": ("####.", "#...#", "#...#", "#...#", "####."),
    "e": ("#####", "#....", "####.", "#....", "#####"),
    "f": ("#####", "#....", "####.", "#....", "#...."),
    "g": (".####", "#....", "#.###", "#...#", ".###."),
    "n": ("#...#", "##..#", "#.#.#", "#..##", "#...#"),
}
_GLYPH_SCALE = 3


def _stamp_glyph(img: np.ndarray, top: int, left: int, tile: int, obj: OfficeEvent) -> None:
    """An object's tile: its colour and its letter, in a ``tile`` x ``tile`` square."""
    img[top : top + tile, left : left + tile] = COLOURS[obj]
    off = (tile - 5 * _GLYPH_SCALE) // 2
    for r, bits in enumerate(_FONT[obj.value]):
        for c, bit in enumerate(bits):
            if bit == "#":
                r0 = top + off + r * _GLYPH_SCALE
                c0 = left + off + c * _GLYPH_SCALE
                img[r0 : r0 + _GLYPH_SCALE, c0 : c0 + _GLYPH_SCALE] = _GLYPH_INK


#: the legend under the map: each object's tile next to the event name formulas use.
LEGEND: tuple[tuple[OfficeEvent, ...], ...] = tuple(
    tuple(list(OfficeEvent)[i : i + 2]) for i in range(0, len(OfficeEvent), 2)
)
_LEGEND_ROW = 24  # pixels per legend row
_LEGEND_TILE = 18


def _draw_legend(width: int) -> np.ndarray:
    img = np.empty((len(LEGEND) * _LEGEND_ROW + 8, width, 3), dtype=np.uint8)
    img[:] = _FLOOR
    column = width // 2
    for r, row in enumerate(LEGEND):
        for c, obj in enumerate(row):
            top, left = 6 + r * _LEGEND_ROW, 10 + c * column
            _stamp_glyph(img, top, left, _LEGEND_TILE, obj)
            text_left = left + _LEGEND_TILE + 8
            assert text_left + text_width(obj.name, 2) <= (c + 1) * column
            draw_text(img, obj.name, top + (_LEGEND_TILE - 14) // 2, text_left, _GLYPH_INK, 2)
    return img


def _draw_background() -> np.ndarray:
    cs, hw = CELL_PIXELS, _WALL_HALF
    img = np.empty((HEIGHT * cs, WIDTH * cs, 3), dtype=np.uint8)
    img[:] = _FLOOR
    img[::cs, :] = _GRID
    img[:, ::cs] = _GRID
    for y in range(HEIGHT):
        for x in range(WIDTH):
            top, left = (HEIGHT - 1 - y) * cs, x * cs
            obj = OBJECTS.get((x, y))
            if obj is not None:
                _stamp_glyph(img, top + 3, left + 3, cs - 6, obj)
    h, w = img.shape[:2]
    for y in range(HEIGHT):
        for x in range(WIDTH):
            top, left = (HEIGHT - 1 - y) * cs, x * cs
            if BLOCKED[x, y, OfficeAction.UP]:
                img[max(top - hw, 0) : top + hw, max(left - hw, 0) : left + cs + hw] = _WALL
            if BLOCKED[x, y, OfficeAction.DOWN]:
                img[top + cs - hw : min(top + cs + hw, h), max(left - hw, 0) : left + cs + hw] = (
                    _WALL
                )
            if BLOCKED[x, y, OfficeAction.LEFT]:
                img[max(top - hw, 0) : top + cs + hw, max(left - hw, 0) : left + hw] = _WALL
            if BLOCKED[x, y, OfficeAction.RIGHT]:
                img[max(top - hw, 0) : top + cs + hw, left + cs - hw : min(left + cs + hw, w)] = (
                    _WALL
                )
    img = np.concatenate([img, _draw_legend(img.shape[1])])
    img.setflags(write=False)
    return img


_BACKGROUND: np.ndarray | None = None


def _background() -> np.ndarray:
    global _BACKGROUND
    if _BACKGROUND is None:
        _BACKGROUND = _draw_background()
    return _BACKGROUND


def _agent_ring_mask() -> np.ndarray:
    cs = CELL_PIXELS
    centre = (cs - 1) / 2.0
    rr, cc = np.mgrid[0:cs, 0:cs]
    dist = np.hypot(rr - centre, cc - centre)
    return (dist >= cs * 0.36) & (dist <= cs * 0.46)


_AGENT_MASK = _agent_ring_mask()


# ----------------------------------------------------------------------------- the world


class OfficeWorld(gymnasium.Env):
    """The classic office world; see the module docstring for the full description."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    width = WIDTH
    height = HEIGHT
    n_states = WIDTH * HEIGHT
    n_actions = 4

    def __init__(self, render_mode: str | None = None) -> None:
        self.render_mode = check_render_mode(render_mode, self.metadata, "OfficeWorld")
        self.action_space = spaces.Discrete(4)
        self.observation_space = spaces.Box(
            low=np.array([0, 0], dtype=np.int64),
            high=np.array([WIDTH - 1, HEIGHT - 1], dtype=np.int64),
            dtype=np.int64,
        )
        self._pos: tuple[int, int] | None = None

    # -- Gymnasium API -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        start = START
        if options is not None:
            if not isinstance(options, dict):
                raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
            unknown = set(options) - {"start"}
            if unknown:
                raise ValueError(
                    f"unknown reset option(s) {sorted(map(str, unknown))}; OfficeWorld accepts "
                    "only 'start': (x, y)"
                )
            if "start" in options:
                start = _cell_of(options["start"], "options['start']")
        self._pos = start
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move one cell (a blocked move stays put); the reward is always 0."""
        if self._pos is None:
            raise RuntimeError("OfficeWorld.step() called before reset()")
        a = self._check_action(action)
        x, y = self._pos
        j = int(_NEXT_INDEX[y * WIDTH + x, a])
        self._pos = (j % WIDTH, j // WIDTH)
        return self._obs(), 0.0, False, False, {}

    def render(self) -> str | np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode("OfficeWorld", self.metadata)
            return None
        if self._pos is None:
            raise RuntimeError("OfficeWorld.render() called before reset()")
        if self.render_mode == "ansi":
            x, y = self._pos
            obj = OBJECTS.get(self._pos)
            where = f"agent at ({x}, {y})" + ("" if obj is None else f" on {obj.name}")
            legend = " ".join(f"{e.value}={e.name}" for e in OfficeEvent)
            return ascii_map(self._pos) + "\n" + where + "\n" + legend + "\n"
        return self._rgb()

    # -- helpers ---------------------------------------------------------------------------

    @property
    def agent_position(self) -> tuple[int, int] | None:
        """The agent's cell (None before the first reset)."""
        return self._pos

    def _obs(self) -> np.ndarray:
        assert self._pos is not None
        return np.array(self._pos, dtype=np.int64)

    def _check_action(self, action: Any) -> int:
        if isinstance(action, (bool, np.bool_)):
            raise TypeError(f"action must be an integer in 0..3, got the boolean {action!r}")
        try:
            arr = np.asarray(action)
        except Exception as exc:  # pragma: no cover - exotic objects
            raise TypeError(f"action must be an integer in 0..3, got {action!r}") from exc
        if arr.shape not in ((), (1,)) or not np.issubdtype(arr.dtype, np.integer):
            raise TypeError(
                f"action must be an integer in 0..3 (up, right, down, left), got {action!r}"
            )
        a = int(arr.reshape(()))
        if not 0 <= a < 4:
            raise ValueError(f"action must be in 0..3 (up, right, down, left), got {a}")
        return a

    def _rgb(self) -> np.ndarray:
        assert self._pos is not None
        img = _background().copy()
        cs = CELL_PIXELS
        x, y = self._pos
        top, left = (HEIGHT - 1 - y) * cs, x * cs
        img[top : top + cs, left : left + cs][_AGENT_MASK] = _AGENT
        return img

    # -- tabular model (for exact solvers) -------------------------------------------------

    def obs_to_index(self, obs: Any) -> int:
        """Index of a ground observation: ``y * 12 + x``."""
        x, y = _cell_of(obs)
        return y * WIDTH + x

    def index_to_obs(self, i: int) -> np.ndarray:
        """The observation ``(x, y)`` of state index ``i``."""
        i = self._check_index(i)
        return np.array((i % WIDTH, i // WIDTH), dtype=np.int64)

    def transition_probabilities(self, i: int, a: int) -> list[tuple[float, int]]:
        """``[(probability, next index)]`` of action ``a`` from index ``i`` (deterministic)."""
        i = self._check_index(i)
        return [(1.0, int(_NEXT_INDEX[i, self._check_action(a)]))]

    def initial_state_distribution(self) -> list[tuple[float, int]]:
        """``[(probability, index)]`` of the default start (2, 1)."""
        return [(1.0, START[1] * WIDTH + START[0])]

    def _check_index(self, i: Any) -> int:
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"state index must be an integer, got {i!r}")
        if not 0 <= int(i) < self.n_states:
            raise ValueError(f"state index {i} out of range 0..{self.n_states - 1}")
        return int(i)


# ----------------------------------------------------------------------------- labelling


class OfficeLF(LabellingFunction):
    """Labels a step with the object on the agent's cell after the move (if any)."""

    event_enum = OfficeEvent

    @event
    def object_reached(self, s: Any, a: Any, s_prime: Any) -> OfficeEvent | None:
        return OBJECTS.get(_cell_of(s_prime, "s_prime"))


# ----------------------------------------------------------------------------- tasks

#: terminal machine state reached when a task is completed.
SUCCESS = -1
#: terminal machine state reached on touching a decoration (reward 0).
FAILURE = -2


class OfficeTask(RewardMachine):
    """Base of the office tasks: names the two terminals in drawings."""

    state_names = {SUCCESS: "done", FAILURE: "fail"}


class CoffeeTask(OfficeTask):
    """Deliver coffee: ``COFFEE``, then ``OFFICE``; never touch a decoration."""

    def _get_state_transitions(self) -> dict:
        return {
            0: {
                "COFFEE AND NOT DECORATION": 1,
                "DECORATION": FAILURE,
                "NOT COFFEE AND NOT DECORATION": 0,
            },
            1: {
                "OFFICE AND NOT DECORATION": SUCCESS,
                "DECORATION": FAILURE,
                "NOT OFFICE AND NOT DECORATION": 1,
            },
        }

    def _get_reward_transitions(self) -> dict:
        return {
            0: {
                "COFFEE AND NOT DECORATION": 0,
                "DECORATION": 0,
                "NOT COFFEE AND NOT DECORATION": 0,
            },
            1: {
                "OFFICE AND NOT DECORATION": 1,
                "DECORATION": 0,
                "NOT OFFICE AND NOT DECORATION": 0,
            },
        }


class MailTask(OfficeTask):
    """Deliver mail: ``MAIL``, then ``OFFICE``; never touch a decoration."""

    def _get_state_transitions(self) -> dict:
        return {
            0: {
                "MAIL AND NOT DECORATION": 1,
                "DECORATION": FAILURE,
                "NOT MAIL AND NOT DECORATION": 0,
            },
            1: {
                "OFFICE AND NOT DECORATION": SUCCESS,
                "DECORATION": FAILURE,
                "NOT OFFICE AND NOT DECORATION": 1,
            },
        }

    def _get_reward_transitions(self) -> dict:
        return {
            0: {
                "MAIL AND NOT DECORATION": 0,
                "DECORATION": 0,
                "NOT MAIL AND NOT DECORATION": 0,
            },
            1: {
                "OFFICE AND NOT DECORATION": 1,
                "DECORATION": 0,
                "NOT OFFICE AND NOT DECORATION": 0,
            },
        }


class CoffeeMailTask(OfficeTask):
    """``COFFEE`` and ``MAIL`` in either order, then ``OFFICE``; never touch a decoration.

    States: 0 = carrying nothing, 1 = coffee, 2 = mail, 3 = both.
    """

    def _get_state_transitions(self) -> dict:
        return {
            0: {
                "COFFEE AND MAIL AND NOT DECORATION": 3,
                "COFFEE AND NOT MAIL AND NOT DECORATION": 1,
                "MAIL AND NOT COFFEE AND NOT DECORATION": 2,
                "DECORATION": FAILURE,
                "NOT COFFEE AND NOT MAIL AND NOT DECORATION": 0,
            },
            1: {
                "MAIL AND NOT DECORATION": 3,
                "DECORATION": FAILURE,
                "NOT MAIL AND NOT DECORATION": 1,
            },
            2: {
                "COFFEE AND NOT DECORATION": 3,
                "DECORATION": FAILURE,
                "NOT COFFEE AND NOT DECORATION": 2,
            },
            3: {
                "OFFICE AND NOT DECORATION": SUCCESS,
                "DECORATION": FAILURE,
                "NOT OFFICE AND NOT DECORATION": 3,
            },
        }

    def _get_reward_transitions(self) -> dict:
        rewards: dict[int, dict[str, float]] = {
            u: dict.fromkeys(edges, 0) for u, edges in self._get_state_transitions().items()
        }
        rewards[3]["OFFICE AND NOT DECORATION"] = 1
        return rewards


class PatrolTask(OfficeTask):
    """Patrol the corners: ``A``, ``B``, ``C``, ``D`` in that order; never touch a decoration."""

    _ORDER = ("A", "B", "C", "D")

    def _get_state_transitions(self) -> dict:
        transitions: dict[int, dict[str, int]] = {}
        for u, mark in enumerate(self._ORDER):
            nxt = u + 1 if u + 1 < len(self._ORDER) else SUCCESS
            transitions[u] = {
                f"{mark} AND NOT DECORATION": nxt,
                "DECORATION": FAILURE,
                f"NOT {mark} AND NOT DECORATION": u,
            }
        return transitions

    def _get_reward_transitions(self) -> dict:
        last = len(self._ORDER) - 1
        return {
            u: {
                f"{mark} AND NOT DECORATION": 1 if u == last else 0,
                "DECORATION": 0,
                f"NOT {mark} AND NOT DECORATION": 0,
            }
            for u, mark in enumerate(self._ORDER)
        }


#: task name (as used in the registered ids) -> machine class.
TASKS: dict[str, type[RewardMachine]] = {
    "Coffee": CoffeeTask,
    "Mail": MailTask,
    "CoffeeMail": CoffeeMailTask,
    "Patrol": PatrolTask,
}


# ----------------------------------------------------------------------------- registry


def make_office_task(
    task: str, render_mode: str | None = None, max_steps: int | None = TIME_LIMIT
) -> CrossProduct:
    """Entry point of the task ids: the cross-product of OfficeWorld with ``TASKS[task]``."""
    if task not in TASKS:
        raise ValueError(f"unknown office task {task!r}; choose one of {sorted(TASKS)}")
    return CrossProduct(
        OfficeWorld(render_mode=render_mode), TASKS[task](), OfficeLF(), max_steps=max_steps
    )


BARE_ID = "gridworlds/Office-v0"
#: every id registered by this module.
ENV_IDS: tuple[str, ...] = (BARE_ID,) + tuple(f"gridworlds/Office-{name}-v0" for name in TASKS)


def register() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (idempotent)."""
    if BARE_ID not in gymnasium.registry:
        gymnasium.register(
            id=BARE_ID, entry_point=f"{__name__}:OfficeWorld", max_episode_steps=TIME_LIMIT
        )
    for name in TASKS:
        env_id = f"gridworlds/Office-{name}-v0"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id, entry_point=f"{__name__}:make_office_task", kwargs={"task": name}
            )
