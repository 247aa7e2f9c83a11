"""The CraftWorld ground env: the maps, their objects and the world (the labelling function
and tasks are in :mod:`gridworlds.craft.tasks`, the full description in
:mod:`gridworlds.craft`).
"""

from __future__ import annotations

import functools
from enum import Enum, IntEnum
from importlib import resources
from typing import Any

import numpy as np

from crm.errors import ArgumentError
from gridworlds.core import GridWorld, disc_mask, grid_canvas, stamp_letter

__all__ = [
    "CELL_PIXELS",
    "COLOURS",
    "MAP_IDS",
    "SIZE",
    "TASKS",
    "TIME_LIMIT",
    "CraftAction",
    "CraftEvent",
    "CraftWorld",
    "load_map",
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
        raise ArgumentError(f"map_id must be an integer in 0..{MAP_IDS[-1]}, got {map_id!r}")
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
        raise ArgumentError(f"{where} is not a {SIZE} x {SIZE} grid")
    bad = set("".join(rows)) - set("XA ") - set(_BY_LETTER)
    if bad:
        raise ArgumentError(f"{where} has unknown characters {sorted(bad)}")
    if sum(r.count("A") for r in rows) != 1:
        raise ArgumentError(f"{where} must have exactly one start 'A'")
    if set(rows[0] + rows[-1] + "".join(r[0] + r[-1] for r in rows)) != {"X"}:
        raise ArgumentError(f"{where} must be walled all around")
    return rows


# ----------------------------------------------------------------------------- drawing

#: pixels per cell: a map letter is 15 px tall in an 18 px cell (5 x 5 font, 3 x), as large as
#: the cell allows, so that it stays legible when the 41 x 41 map is shrunk to a phone's width
CELL_PIXELS = 18
_GRID = (226, 226, 220)
_WALL = (60, 60, 68)
#: tile colour of each object.
COLOURS: dict[CraftEvent, tuple[int, int, int]] = {
    CraftEvent.WOOD: (205, 160, 110),  # light enough for the dark letter on it
    CraftEvent.TOOLSHED: (186, 146, 255),
    CraftEvent.WORKBENCH: (255, 183, 77),
    CraftEvent.GRASS: (110, 200, 90),
    CraftEvent.FACTORY: (90, 150, 250),
    CraftEvent.IRON: (150, 150, 160),
    CraftEvent.GOLD: (245, 205, 40),
    CraftEvent.GEM: (229, 57, 153),
}


_INK = (25, 25, 25)


@functools.cache
def _background(map_id: int) -> np.ndarray:
    cs = CELL_PIXELS
    img = grid_canvas(SIZE, SIZE, cs, _GRID)
    for r, row in enumerate(load_map(map_id)):
        for c, ch in enumerate(row):
            cell = img[r * cs:(r + 1) * cs, c * cs:(c + 1) * cs]
            if ch == "X":
                cell[:] = _WALL
            elif ch in _BY_LETTER:
                cell[1:-1, 1:-1] = COLOURS[_BY_LETTER[ch]]
                stamp_letter(cell, ch, _INK, scale=3)
    img.setflags(write=False)
    return img


_AGENT_MASK = disc_mask(CELL_PIXELS, outer=0.32)


# ----------------------------------------------------------------------------- the world


class CraftWorld(GridWorld):
    """The CraftWorld grid; see :mod:`gridworlds.craft` for the full description.

    A :class:`~gridworlds.core.GridWorld` on cells ``(row, column)``; state index
    ``row * 41 + column``.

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

    metadata: dict[str, Any] = {"render_modes": ["ansi", "rgb_array"], "render_fps": 8}

    size = SIZE
    n_states = SIZE * SIZE
    _name = "CraftWorld"
    _shape = (SIZE, SIZE)
    _axes = ("row", "column")
    _agent_mask = _AGENT_MASK

    def __init__(self, map_id: int = 0, render_mode: str | None = None) -> None:
        self.map_id = _check_map_id(map_id)
        self.rows = load_map(self.map_id)
        start = next((r, row.index("A")) for r, row in enumerate(self.rows) if "A" in row)
        super().__init__(start, _successors(self.map_id), render_mode)

    def object_at(self, cell: Any) -> CraftEvent | None:
        """The object on a cell (a ``(row, column)`` pair or observation), or None."""
        r, c = self._cell_of(cell, "cell")
        return _BY_LETTER.get(self.rows[r][c])

    def _index(self, cell: tuple[int, int]) -> int:
        return cell[0] * SIZE + cell[1]

    def _cell(self, i: int) -> tuple[int, int]:
        return divmod(i, SIZE)

    def _check_start(self, cell: tuple[int, int]) -> tuple[int, int]:
        if self.rows[cell[0]][cell[1]] == "X":
            raise ArgumentError(f"options['start'] {cell} is a wall")
        return cell

    def _ansi(self, pos: tuple[int, int]) -> str:
        r, c = pos
        rows = [row.replace("A", " ") for row in self.rows]
        rows[r] = rows[r][:c] + "@" + rows[r][c + 1:]
        obj = self.object_at(pos)
        where = f"agent at ({r}, {c})" + ("" if obj is None else f" on {obj.name}")
        return "\n".join(rows) + "\n" + where + "\n"

    def _background(self) -> np.ndarray:
        return _background(self.map_id)

    def _top_left(self, pos: tuple[int, int]) -> tuple[int, int]:
        return pos[0] * CELL_PIXELS, pos[1] * CELL_PIXELS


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
