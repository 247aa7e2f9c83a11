"""CraftWorld: the Minecraft-like crafting grid of the JAIR reward-machine experiments.

Description
-----------
A deterministic 41 x 41 grid (rows 0..40 from the top, columns 0..40 from the left) from
Toro Icarte et al., `"Reward Machines: Exploiting Reward Function Structure in Reinforcement
Learning" <https://arxiv.org/abs/2010.03950>`_ (JAIR 2022). The outer ring is wall; the
39 x 39 interior is open floor with raw materials and workplaces scattered on it. The world
comes in the 11 maps of the paper's code (``map_id=0..10``; the paper's experiments use maps
1 to 10), read from the package's data (``gridworlds/data/jair/maps``). In a map file ``X``
is a wall, ``A`` the agent's start, a lower-case letter an object, a space empty floor.
``CraftWorld(render_mode="ansi").render()`` draws the map as text, the agent as ``@``.

Actions
-------
``Discrete(4)``, see :class:`CraftAction`: 0 = up (row - 1), 1 = right (column + 1),
2 = down (row + 1), 3 = left (column - 1). Moves are deterministic; a move into a wall
leaves the agent where it is. Stepping before ``reset`` raises
``gymnasium.error.ResetNeeded``.

Observation
-----------
The agent's cell as an integer vector ``(row, column)``: ``Box(low=(0, 0), high=(40, 40),
dtype=int64)``. The world exposes its tabular model for exact solvers (:mod:`crm.solve`):
``n_states`` (1681, walls included, never reached), ``n_actions`` (4), ``obs_to_index`` /
``index_to_obs`` (index = ``row * 41 + column``), ``transition_probabilities(i, a)`` and
``initial_state_distribution()``. ``reset(options={"start": (row, column)})`` starts on
another floor cell (``initial_state_distribution`` always describes the map's start).

Events
------
The label of a step is the object on the agent's cell *after* the move (no event on empty
floor, none at reset). A label holds while the agent stays on the object: bumping a wall
from it fires it again. :class:`CraftLF` emits :class:`CraftEvent`, whose values are the
map letters (the propositions of the task files):

============== ====== ============================
event          letter what
============== ====== ============================
``WOOD``       a      raw material
``TOOLSHED``   b      workplace
``WORKBENCH``  c      workplace
``GRASS``      d      raw material
``FACTORY``    e      workplace
``IRON``       f      raw material
``GOLD``       g      raw material
``GEM``        h      raw material
============== ====== ============================

Tasks
-----
The ten reward machines of the paper, read from its task files (``t1.txt`` .. ``t10.txt``
in ``gridworlds/data/jair/craft``) with :meth:`crm.automaton.Machine.from_jair`; each pays
1 on its last edge and 0 otherwise, and every state's edges cover every label (nothing
"falls off"). :data:`TASKS` names them after what they make:

=========== ==== ==========================================================
task        file events, in the order the machine needs them
=========== ==== ==========================================================
``Plank``   t1   wood, then toolshed
``Stick``   t2   wood, then workbench
``Cloth``   t3   grass, then factory
``Rope``    t4   grass, then toolshed
``Bridge``  t5   wood and iron (either order), then factory
``Bed``     t6   wood then toolshed, and grass (in the orders allowed), then workbench
``Axe``     t7   wood then workbench, and iron, then toolshed
``Shears``  t8   wood and iron (either order), then workbench
``Gold``    t9   wood and iron (either order), then factory, then gold
``Gem``     t10  wood then workbench, and iron, then toolshed, then gem
=========== ==== ==========================================================

:func:`task_machine` builds one (a :class:`CraftTask`); :func:`make_craft_task` its
cross-product with the world.

Termination
-----------
The ground world never terminates (``terminated`` is always False, its reward always 0).
``gridworlds/Craft-v0`` is truncated after 1000 steps by a ``TimeLimit``; the task ids end
when the task's machine reaches its terminal state and are truncated after 1000 steps, as
in the paper's code.

Registered ids
--------------
:func:`register` (called by ``import gridworlds``) registers :data:`ENV_IDS`:

* ``gridworlds/Craft-v0`` -- the bare world;
* ``gridworlds/Craft-Plank-v0``, ``-Stick-``, ``-Cloth-``, ``-Rope-``, ``-Bridge-``,
  ``-Bed-``, ``-Axe-``, ``-Shears-``, ``-Gold-``, ``-Gem-v0`` -- the cross-product of the
  world with each task (``CrossProduct(CraftWorld(map_id), task_machine(task), CraftLF(),
  max_steps=1000)``), built by :func:`make_craft_task`;
* ``gridworlds/Craft-MultiTask-v0`` -- all ten tasks over one world, one per episode in
  round-robin order (a :class:`crm.multitask.MultiTaskCrossProduct`, the paper's
  multi-task experiment), built by :func:`make_craft_multitask`.

Every id takes ``map_id=0..10`` (default 0) and ``render_mode`` (``"ansi"`` or
``"rgb_array"``); the task ids also take ``max_steps``.
"""

from __future__ import annotations

import functools
from enum import Enum, IntEnum
from importlib import resources
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from crm.automaton import RewardMachine
from crm.crossproduct import CrossProduct
from crm.label import LabellingFunction, event
from crm.multitask import MultiTaskCrossProduct
from gridworlds.core import check_render_mode, warn_no_render_mode

__all__ = [
    "ENV_IDS",
    "MAP_IDS",
    "TASKS",
    "CraftAction",
    "CraftEvent",
    "CraftLF",
    "CraftTask",
    "CraftWorld",
    "load_map",
    "make_craft_multitask",
    "make_craft_task",
    "register",
    "task_machine",
]

SIZE = 41
TIME_LIMIT = 1000
#: the map ids of the paper's code (its experiments use 1..10).
MAP_IDS: tuple[int, ...] = tuple(range(11))
#: task name (as in the registered ids) -> number of its task file (``t<n>.txt``).
TASKS: dict[str, int] = {
    "Plank": 1, "Stick": 2, "Cloth": 3, "Rope": 4, "Bridge": 5,
    "Bed": 6, "Axe": 7, "Shears": 8, "Gold": 9, "Gem": 10,
}


class CraftAction(IntEnum):
    """The four deterministic moves."""

    UP = 0
    RIGHT = 1
    DOWN = 2
    LEFT = 3


#: (row delta, column delta) of each action.
_DELTAS = ((-1, 0), (0, 1), (1, 0), (0, -1))


class CraftEvent(Enum):
    """The objects of CraftWorld; the value is the letter of the maps and task files."""

    WOOD = "a"
    TOOLSHED = "b"
    WORKBENCH = "c"
    GRASS = "d"
    FACTORY = "e"
    IRON = "f"
    GOLD = "g"
    GEM = "h"


_BY_LETTER = {e.value: e for e in CraftEvent}


def _data(*parts: str) -> str:
    return resources.files("gridworlds").joinpath("data", "jair", *parts).read_text("utf-8")


def _check_map_id(map_id: Any) -> int:
    if isinstance(map_id, bool) or not isinstance(map_id, (int, np.integer)) or (
            int(map_id) not in MAP_IDS):
        raise ValueError(f"map_id must be an integer in 0..{MAP_IDS[-1]}, got {map_id!r}")
    return int(map_id)


@functools.cache
def load_map(map_id: int = 0) -> tuple[str, ...]:
    """The rows of a map file, top to bottom (41 strings of 41 characters).

    Args:
        map_id: which map, ``0..10``.

    Returns:
        the rows; ``X`` wall, ``A`` start, a letter of :class:`CraftEvent` an object, a
        space empty floor.

    Raises:
        ValueError: an unknown ``map_id``, or a map file that is not a 41 x 41 grid with one
            start, a wall all around and only known letters.

    Example:
        >>> rows = load_map(0)
        >>> len(rows), len(rows[0]), rows[0][:5]
        (41, 41, 'XXXXX')
        >>> [(r, row.index("A")) for r, row in enumerate(rows) if "A" in row]
        [(20, 20)]
    """
    map_id = _check_map_id(map_id)
    rows = tuple(r for r in _data("maps", f"map_{map_id}.txt").split("\n") if r.strip())
    where = f"map_{map_id}.txt"
    if len(rows) != SIZE or any(len(r) != SIZE for r in rows):
        raise ValueError(f"{where} is not a {SIZE} x {SIZE} grid")
    bad = set("".join(rows)) - set("XA ") - set(_BY_LETTER)
    if bad:
        raise ValueError(f"{where} has unknown characters {sorted(bad)}")
    if sum(r.count("A") for r in rows) != 1:
        raise ValueError(f"{where} must have exactly one start 'A'")
    if set(rows[0] + rows[-1] + "".join(r[0] + r[-1] for r in rows)) != {"X"}:
        raise ValueError(f"{where} must be walled all around")
    return rows


# ----------------------------------------------------------------------------- drawing

CELL_PIXELS = 14
_FLOOR = (250, 250, 246)
_GRID = (226, 226, 220)
_WALL = (60, 60, 68)
_AGENT = (0, 0, 0)
#: tile colour of each object.
COLOURS: dict[CraftEvent, tuple[int, int, int]] = {
    CraftEvent.WOOD: (160, 110, 60),
    CraftEvent.TOOLSHED: (186, 146, 255),
    CraftEvent.WORKBENCH: (255, 183, 77),
    CraftEvent.GRASS: (110, 200, 90),
    CraftEvent.FACTORY: (90, 150, 250),
    CraftEvent.IRON: (150, 150, 160),
    CraftEvent.GOLD: (245, 205, 40),
    CraftEvent.GEM: (229, 57, 153),
}


# 5x5 letters drawn (scaled 2x) on the object tiles: the map letters
_FONT = {
    "a": (".###.", "#...#", "#####", "#...#", "#...#"),
    "b": ("####.", "#...#", "####.", "#...#", "####."),
    "c": (".####", "#....", "#....", "#....", ".####"),
    "d": ("####.", "#...#", "#...#", "#...#", "####."),
    "e": ("#####", "#....", "####.", "#....", "#####"),
    "f": ("#####", "#....", "####.", "#....", "#...."),
    "g": (".####", "#....", "#.###", "#...#", ".###."),
    "h": ("#...#", "#...#", "#####", "#...#", "#...#"),
}
_INK = (25, 25, 25)


@functools.cache
def _background(map_id: int) -> np.ndarray:
    cs = CELL_PIXELS
    img = np.empty((SIZE * cs, SIZE * cs, 3), dtype=np.uint8)
    img[:] = _FLOOR
    img[::cs, :] = _GRID
    img[:, ::cs] = _GRID
    for r, row in enumerate(load_map(map_id)):
        for c, ch in enumerate(row):
            cell = img[r * cs:(r + 1) * cs, c * cs:(c + 1) * cs]
            if ch == "X":
                cell[:] = _WALL
            elif ch in _BY_LETTER:
                cell[1:-1, 1:-1] = COLOURS[_BY_LETTER[ch]]
                glyph = np.kron(np.array([[b == "#" for b in row] for row in _FONT[ch]]),
                                np.ones((2, 2), dtype=bool))
                off = (cs - glyph.shape[0]) // 2
                cell[off:off + glyph.shape[0], off:off + glyph.shape[1]][glyph] = _INK
    img.setflags(write=False)
    return img


def _agent_mask() -> np.ndarray:
    cs = CELL_PIXELS
    centre = (cs - 1) / 2.0
    rr, cc = np.mgrid[0:cs, 0:cs]
    return np.hypot(rr - centre, cc - centre) <= cs * 0.32


_AGENT_MASK = _agent_mask()


# ----------------------------------------------------------------------------- the world


class CraftWorld(gym.Env):
    """The CraftWorld grid; see the module docstring for the full description.

    Args:
        map_id: which of the 11 maps, ``0..10``.
        render_mode: ``None``, ``"ansi"`` (the map as text) or ``"rgb_array"``.

    Raises:
        ValueError: an unknown ``map_id`` or ``render_mode``.

    Example:
        >>> world = CraftWorld(map_id=1)
        >>> obs, info = world.reset(seed=0)
        >>> obs, world.object_at(obs)
        (array([20, 20]), None)
        >>> obs, reward, terminated, truncated, info = world.step(CraftAction.UP)
        >>> obs, reward, terminated, truncated
        (array([19, 20]), 0.0, False, False)
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}

    size = SIZE
    n_states = SIZE * SIZE
    n_actions = 4

    def __init__(self, map_id: int = 0, render_mode: str | None = None) -> None:
        self.map_id = _check_map_id(map_id)
        self.render_mode = check_render_mode(render_mode, self.metadata, "CraftWorld")
        self.rows = load_map(self.map_id)
        self.action_space = spaces.Discrete(4)
        self.observation_space = spaces.Box(
            low=np.zeros(2, dtype=np.int64), high=np.full(2, SIZE - 1, dtype=np.int64),
            dtype=np.int64,
        )
        self.start = next((r, row.index("A")) for r, row in enumerate(self.rows) if "A" in row)
        self._next = _successors(self.map_id)
        self._pos: tuple[int, int] | None = None

    # -- Gymnasium API -------------------------------------------------------------------

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        start = self.start
        if options is not None:
            if not isinstance(options, dict):
                raise TypeError(f"options must be a dict or None, got {type(options).__name__}")
            unknown = set(options) - {"start"}
            if unknown:
                raise ValueError(
                    f"unknown reset option(s) {sorted(map(str, unknown))}; CraftWorld accepts "
                    "only 'start': (row, column)"
                )
            if "start" in options:
                start = self._cell_of(options["start"], "options['start']")
                if self.rows[start[0]][start[1]] == "X":
                    raise ValueError(f"options['start'] {start} is a wall")
        self._pos = start
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move one cell (into a wall: stay); the reward is always 0."""
        if self._pos is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        a = self._check_action(action)
        r, c = self._pos
        j = self._next[r * SIZE + c][a]
        self._pos = divmod(j, SIZE)
        return self._obs(), 0.0, False, False, {}

    def render(self) -> str | np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode("CraftWorld", self.metadata)
            return None
        if self._pos is None:
            raise gym.error.ResetNeeded("call reset() before render()")
        r, c = self._pos
        if self.render_mode == "ansi":
            rows = [row.replace("A", " ") for row in self.rows]
            rows[r] = rows[r][:c] + "@" + rows[r][c + 1:]
            obj = self.object_at(self._pos)
            where = f"agent at ({r}, {c})" + ("" if obj is None else f" on {obj.name}")
            return "\n".join(rows) + "\n" + where + "\n"
        img = _background(self.map_id).copy()
        cs = CELL_PIXELS
        img[r * cs:(r + 1) * cs, c * cs:(c + 1) * cs][_AGENT_MASK] = _AGENT
        return img

    # -- helpers ---------------------------------------------------------------------------

    @property
    def agent_position(self) -> tuple[int, int] | None:
        """The agent's ``(row, column)`` (None before the first reset)."""
        return self._pos

    def object_at(self, cell: Any) -> CraftEvent | None:
        """The object on a cell (a ``(row, column)`` pair or observation), or None."""
        r, c = self._cell_of(cell, "cell")
        return _BY_LETTER.get(self.rows[r][c])

    def _obs(self) -> np.ndarray:
        assert self._pos is not None
        return np.array(self._pos, dtype=np.int64)

    @staticmethod
    def _cell_of(obs: Any, what: str) -> tuple[int, int]:
        try:
            arr = np.asarray(obs, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{what} must be a (row, column) pair, got {obs!r}") from exc
        if arr.shape != (2,) or not np.all(np.isfinite(arr)) or not np.array_equal(
                arr, np.rint(arr)):
            raise ValueError(f"{what} must be a (row, column) pair of integers, got {obs!r}")
        r, c = int(arr[0]), int(arr[1])
        if not (0 <= r < SIZE and 0 <= c < SIZE):
            raise ValueError(f"{what} {(r, c)} is off the grid (0..{SIZE - 1} each)")
        return r, c

    @staticmethod
    def _check_action(action: Any) -> int:
        if isinstance(action, (bool, np.bool_)):
            raise TypeError(f"action must be an integer in 0..3, got the boolean {action!r}")
        arr = np.asarray(action)
        if arr.shape not in ((), (1,)) or not np.issubdtype(arr.dtype, np.integer):
            raise TypeError(
                f"action must be an integer in 0..3 (up, right, down, left), got {action!r}")
        a = int(arr.reshape(()))
        if not 0 <= a < 4:
            raise ValueError(f"action must be in 0..3 (up, right, down, left), got {a}")
        return a

    # -- tabular model (for exact solvers) -------------------------------------------------

    def obs_to_index(self, obs: Any) -> int:
        """Index of a ground observation: ``row * 41 + column``."""
        r, c = self._cell_of(obs, "observation")
        return r * SIZE + c

    def index_to_obs(self, i: int) -> np.ndarray:
        """The observation ``(row, column)`` of state index ``i``."""
        return np.array(divmod(self._check_index(i), SIZE), dtype=np.int64)

    def transition_probabilities(self, i: int, a: int) -> list[tuple[float, int]]:
        """``[(probability, next index)]`` of action ``a`` from index ``i`` (deterministic)."""
        return [(1.0, self._next[self._check_index(i)][self._check_action(a)])]

    def initial_state_distribution(self) -> list[tuple[float, int]]:
        """``[(probability, index)]`` of the map's start."""
        return [(1.0, self.start[0] * SIZE + self.start[1])]

    def _check_index(self, i: Any) -> int:
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise TypeError(f"state index must be an integer, got {i!r}")
        if not 0 <= int(i) < self.n_states:
            raise ValueError(f"state index {i} out of range 0..{self.n_states - 1}")
        return int(i)


@functools.cache
def _successors(map_id: int) -> tuple[tuple[int, ...], ...]:
    """``next[i][a]``: the index reached by action ``a`` from index ``i`` (walls block)."""
    rows = load_map(map_id)
    out = []
    for i in range(SIZE * SIZE):
        r, c = divmod(i, SIZE)
        moves = []
        for dr, dc in _DELTAS:
            r2, c2 = r + dr, c + dc
            blocked = not (0 <= r2 < SIZE and 0 <= c2 < SIZE) or rows[r2][c2] == "X"
            moves.append(i if blocked else r2 * SIZE + c2)
        out.append(tuple(moves))
    return tuple(out)


# ----------------------------------------------------------------------------- labelling


class CraftLF(LabellingFunction):
    """Labels a step with the object on the agent's cell after the move (if any).

    Args:
        map_id: the map whose objects are read.

    Example:
        >>> lf = CraftLF(map_id=0)
        >>> lf(None, CraftAction.LEFT, np.array([31, 36]))
        {<CraftEvent.WOOD: 'a'>}
    """

    event_enum = CraftEvent

    def __init__(self, map_id: int = 0) -> None:
        super().__init__()
        self.map_id = _check_map_id(map_id)
        self._rows = load_map(self.map_id)

    @event
    def object_reached(self, s: Any, a: Any, s_prime: Any) -> CraftEvent | None:
        return _BY_LETTER.get(self._rows[int(s_prime[0])][int(s_prime[1])])


# ----------------------------------------------------------------------------- tasks


class CraftTask(RewardMachine):
    """A CraftWorld task machine (read from the paper's task files by :func:`task_machine`).

    Example:
        >>> rm = task_machine("Plank")
        >>> type(rm).__name__, rm.nonterminal_states, rm.events
        ('CraftTask', [0, 1], ['WOOD', 'TOOLSHED'])
    """

    state_names = {-1: "done"}


def task_machine(task: str) -> CraftTask:
    """The machine of a CraftWorld task, read from its task file.

    Args:
        task: a key of :data:`TASKS` (``"Plank"`` .. ``"Gem"``).

    Returns:
        a new :class:`CraftTask` over :class:`CraftEvent`.

    Raises:
        ValueError: an unknown task.

    Example:
        >>> rm = task_machine("Gem")
        >>> len(rm.nonterminal_states), rm.transition(0, (), {CraftEvent.WOOD})[0]
        (7, 1)
    """
    if task not in TASKS:
        raise ValueError(f"unknown CraftWorld task {task!r}; choose one of {list(TASKS)}")
    text = _data("craft", f"t{TASKS[task]}.txt")
    return CraftTask.from_jair(text, CraftEvent, semantics="explicit")


def make_craft_task(
    task: str, map_id: int = 0, render_mode: str | None = None,
    max_steps: int | None = TIME_LIMIT,
) -> CrossProduct:
    """Entry point of the task ids: CraftWorld x ``task_machine(task)``, labelled by CraftLF.

    Example:
        >>> env = make_craft_task("Plank", map_id=3)
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, info["machine_state"]    # (row, column) + one-hot of 3 machine states
        ((5,), 0)
    """
    machine = task_machine(task)
    world = CraftWorld(map_id=map_id, render_mode=render_mode)
    return CrossProduct(world, machine, CraftLF(map_id=map_id), max_steps=max_steps)


def make_craft_multitask(
    map_id: int = 0, render_mode: str | None = None, max_steps: int | None = TIME_LIMIT,
    tasks: tuple[str, ...] | None = None,
) -> MultiTaskCrossProduct:
    """Entry point of ``gridworlds/Craft-MultiTask-v0``: the ten tasks (or ``tasks``), one
    per episode, round-robin, over one CraftWorld map.

    Example:
        >>> env = make_craft_multitask(map_id=2)
        >>> [env.reset()[1]["task"] for _ in range(3)]
        ['Plank', 'Stick', 'Cloth']
        >>> len(env.machine.nonterminal_states)        # every state of every task
        40
    """
    names = tuple(TASKS) if tasks is None else tuple(tasks)
    world = CraftWorld(map_id=map_id, render_mode=render_mode)
    return MultiTaskCrossProduct(world, [task_machine(n) for n in names], CraftLF(map_id=map_id),
                                 max_steps=max_steps, names=names)


BARE_ID = "gridworlds/Craft-v0"
MULTITASK_ID = "gridworlds/Craft-MultiTask-v0"
#: every id registered by this module.
ENV_IDS: tuple[str, ...] = ((BARE_ID,) + tuple(f"gridworlds/Craft-{name}-v0" for name in TASKS)
                            + (MULTITASK_ID,))


def register() -> None:
    """Register :data:`ENV_IDS` with Gymnasium (idempotent)."""
    if BARE_ID not in gym.registry:
        gym.register(id=BARE_ID, entry_point=f"{__name__}:CraftWorld",
                     max_episode_steps=TIME_LIMIT)
    for name in TASKS:
        env_id = f"gridworlds/Craft-{name}-v0"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{__name__}:make_craft_task",
                         kwargs={"task": name})
    if MULTITASK_ID not in gym.registry:
        gym.register(id=MULTITASK_ID, entry_point=f"{__name__}:make_craft_multitask")
