"""The OfficeWorld ground env: the map, its objects and the world (its labelling function and
tasks are in :mod:`gridworlds.office.tasks`, the full description in
:mod:`gridworlds.office`).
"""

from __future__ import annotations

from enum import Enum, IntEnum
from typing import Any

import numpy as np

from gridworlds.core import (
    FLOOR_COLOUR,
    GridWorld,
    check_cell,
    disc_mask,
    draw_text,
    grid_canvas,
    stamp_letter,
    text_width,
)

__all__ = [
    "BLOCKED",
    "CELL_PIXELS",
    "COLOURS",
    "HEIGHT",
    "INK_COLOUR",
    "LEGEND",
    "OBJECTS",
    "START",
    "TIME_LIMIT",
    "WALL_COLOUR",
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


def _build_next_index() -> tuple[tuple[int, ...], ...]:
    """``next_index[i][a]``: the state index reached by action ``a`` from index ``i``."""
    table = []
    for i in range(WIDTH * HEIGHT):
        y, x = divmod(i, WIDTH)
        row = []
        for a, (dx, dy) in enumerate(_DELTAS):
            nx, ny = (x, y) if BLOCKED[x, y, a] else (x + dx, y + dy)
            row.append(ny * WIDTH + nx)
        table.append(tuple(row))
    return tuple(table)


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
WALL_COLOUR = (45, 45, 52)  #: colour of the walls in an rgb frame (to find them in one)
INK_COLOUR = (20, 20, 20)  #: colour of the letters and the legend's text in an rgb frame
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
    stamp_letter(region, obj.value, INK_COLOUR, _GLYPH_SCALE)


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
            draw_text(img, obj.name, top + (_LEGEND_TILE - 14) // 2, text_left, INK_COLOUR, 2)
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
                img[max(top - hw, 0) : top + hw, max(left - hw, 0) : left + cs + hw] = WALL_COLOUR
            if BLOCKED[x, y, OfficeAction.DOWN]:
                img[top + cs - hw : min(top + cs + hw, h), max(left - hw, 0) : left + cs + hw] = (
                    WALL_COLOUR
                )
            if BLOCKED[x, y, OfficeAction.LEFT]:
                img[max(top - hw, 0) : top + cs + hw, max(left - hw, 0) : left + hw] = WALL_COLOUR
            if BLOCKED[x, y, OfficeAction.RIGHT]:
                img[max(top - hw, 0) : top + cs + hw, left + cs - hw : min(left + cs + hw, w)] = (
                    WALL_COLOUR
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


class OfficeWorld(GridWorld):
    """The classic office world; see :mod:`gridworlds.office` for the full description.

    A :class:`~gridworlds.core.GridWorld` on cells ``(x, y)``; state index ``y * 12 + x``.
    """

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 4}

    width = WIDTH
    height = HEIGHT
    n_states = WIDTH * HEIGHT
    _name = "OfficeWorld"
    _shape = (WIDTH, HEIGHT)
    _axes = ("x", "y")
    _agent_mask = _AGENT_MASK

    def __init__(self, render_mode: str | None = None) -> None:
        super().__init__(START, _NEXT_INDEX, render_mode)

    def _index(self, cell: tuple[int, int]) -> int:
        return cell[1] * WIDTH + cell[0]

    def _cell(self, i: int) -> tuple[int, int]:
        return i % WIDTH, i // WIDTH

    def _ansi(self, pos: tuple[int, int]) -> str:
        x, y = pos
        obj = OBJECTS.get(pos)
        where = f"agent at ({x}, {y})" + ("" if obj is None else f" on {obj.name}")
        legend = " ".join(f"{e.value}={e.name}" for e in OfficeEvent)
        return ascii_map(pos) + "\n" + where + "\n" + legend + "\n"

    def _background(self) -> np.ndarray:
        return _background()

    def _top_left(self, pos: tuple[int, int]) -> tuple[int, int]:
        return (HEIGHT - 1 - pos[1]) * CELL_PIXELS, pos[0] * CELL_PIXELS
