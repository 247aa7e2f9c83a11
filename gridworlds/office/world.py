"""The OfficeWorld ground env: the map, its objects and the world (its labelling function and
tasks are in :mod:`gridworlds.office.tasks`, the full description in
:mod:`gridworlds.office`).
"""

from __future__ import annotations

from enum import Enum, IntEnum
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from gridworlds.core import (
    AGENT_COLOUR,
    FLOOR_COLOUR,
    check_cell,
    check_discrete_action,
    check_render_mode,
    check_reset_options,
    check_state_index,
    disc_mask,
    draw_text,
    grid_canvas,
    require_reset,
    stamp_letter,
    text_width,
    warn_no_render_mode,
)

__all__ = [
    "BLOCKED",
    "CELL_PIXELS",
    "COLOURS",
    "HEIGHT",
    "LEGEND",
    "OBJECTS",
    "START",
    "TIME_LIMIT",
    "WIDTH",
    "OfficeAction",
    "OfficeEvent",
    "OfficeWorld",
    "ascii_map",
    "object_at",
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
_ACTION_NAMES = ("up", "right", "down", "left")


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


#: ``BLOCKED[x, y, a]`` is True when action ``a`` from cell (x, y) hits a wall (read-only).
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
    return check_cell(obs, (WIDTH, HEIGHT), what)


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
_GRID = (214, 214, 208)
_WALL = (45, 45, 52)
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
_GLYPH_SCALE = 3


def _stamp_glyph(img: np.ndarray, top: int, left: int, tile: int, obj: OfficeEvent) -> None:
    """An object's tile: its colour and its letter, in a ``tile`` x ``tile`` square."""
    region = img[top : top + tile, left : left + tile]
    region[:] = COLOURS[obj]
    stamp_letter(region, obj.value, _GLYPH_INK, _GLYPH_SCALE)


#: the legend under the map: each object's tile next to the event name formulas use.
LEGEND: tuple[tuple[OfficeEvent, ...], ...] = tuple(
    tuple(list(OfficeEvent)[i : i + 2]) for i in range(0, len(OfficeEvent), 2)
)
_LEGEND_ROW = 24  # pixels per legend row
_LEGEND_TILE = 18


def _draw_legend(width: int) -> np.ndarray:
    img = np.empty((len(LEGEND) * _LEGEND_ROW + 8, width, 3), dtype=np.uint8)
    img[:] = FLOOR_COLOUR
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
    img = grid_canvas(HEIGHT, WIDTH, cs, _GRID)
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


_AGENT_MASK = disc_mask(CELL_PIXELS, outer=0.46, inner=0.36)  # a ring


# ----------------------------------------------------------------------------- the world


class OfficeWorld(gymnasium.Env):
    """The classic office world; see :mod:`gridworlds.office` for the full description."""

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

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
        opts = check_reset_options(options, {"start": "(x, y)"}, "OfficeWorld")
        start = START
        if "start" in opts:
            start = _cell_of(opts["start"], "options['start']")
        self._pos = start
        return self._obs(), {}

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Move one cell (a blocked move stays put); the reward is always 0."""
        x, y = require_reset(self._pos, "OfficeWorld")
        a = self._check_action(action)
        j = int(_NEXT_INDEX[y * WIDTH + x, a])
        self._pos = (j % WIDTH, j // WIDTH)
        return self._obs(), 0.0, False, False, {}

    def render(self) -> str | np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode("OfficeWorld", self.metadata)
            return None
        pos = require_reset(self._pos, "OfficeWorld", "render")
        if self.render_mode == "ansi":
            x, y = pos
            obj = OBJECTS.get(pos)
            where = f"agent at ({x}, {y})" + ("" if obj is None else f" on {obj.name}")
            legend = " ".join(f"{e.value}={e.name}" for e in OfficeEvent)
            return ascii_map(pos) + "\n" + where + "\n" + legend + "\n"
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
        return check_discrete_action(action, 4, "OfficeWorld", _ACTION_NAMES)

    def _rgb(self) -> np.ndarray:
        assert self._pos is not None
        img = _background().copy()
        cs = CELL_PIXELS
        x, y = self._pos
        top, left = (HEIGHT - 1 - y) * cs, x * cs
        img[top : top + cs, left : left + cs][_AGENT_MASK] = AGENT_COLOUR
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
        return check_state_index(i, self.n_states, "OfficeWorld")
