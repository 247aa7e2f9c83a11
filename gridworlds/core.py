"""Machinery shared by the worlds: ``render_mode`` checks, and a bitmap font for pictures.

Every world checks its ``render_mode`` with :func:`check_render_mode` and warns through
:func:`warn_no_render_mode`, so that the messages read the same in every world and task.
:func:`draw_text` writes capital letters into ``rgb_array`` pictures (legends, letters).

>>> check_render_mode("ansi", {"render_modes": ["ansi", "rgb_array"]}, "MyWorld")
'ansi'
>>> text_width("COFFEE", scale=2)
70
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium
import numpy as np

__all__ = ["FONT", "check_render_mode", "draw_text", "glyph", "text_width", "warn_no_render_mode"]


def _modes(metadata: Mapping[str, Any]) -> list[str]:
    return list(metadata.get("render_modes", []))


def check_render_mode(
    render_mode: str | None, metadata: Mapping[str, Any], owner: str
) -> str | None:
    """Return ``render_mode`` if the env's ``metadata["render_modes"]`` has it (or it is ``None``).

    Args:
        render_mode: the requested mode.
        metadata: the env's metadata.
        owner: the env's name, for the message.

    Raises:
        ValueError: the mode is not one of the declared ones.

    Example:
        >>> check_render_mode("human", {"render_modes": ["ansi", "rgb_array"]}, "OfficeWorld")
        ... # doctest: +NORMALIZE_WHITESPACE
        Traceback (most recent call last):
            ...
        ValueError: OfficeWorld: unsupported render_mode 'human'; choose 'ansi', 'rgb_array'
        or None
    """
    modes = _modes(metadata)
    if render_mode is not None and render_mode not in modes:
        raise ValueError(
            f"{owner}: unsupported render_mode {render_mode!r}; choose "
            f"{', '.join(repr(m) for m in modes)} or None"
        )
    return render_mode


def warn_no_render_mode(owner: str, metadata: Mapping[str, Any]) -> None:
    """Warn (through Gymnasium's logger) that ``render()`` was called without a render mode.

    Example:
        >>> import warnings
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     warn_no_render_mode("OfficeWorld", {"render_modes": ["ansi", "rgb_array"]})
        >>> "create the env with render_mode='ansi' or 'rgb_array'" in str(caught[0].message)
        True
    """
    modes = " or ".join(repr(m) for m in _modes(metadata))
    gymnasium.logger.warn(
        f"{owner}.render() called without a render_mode; create the env with "
        f"render_mode={modes}"
    )


# 5 x 7 capital letters ("#" is ink), for legends and labels in rgb_array pictures
_FONT_ROWS: dict[str, tuple[str, ...]] = {
    "A": (".###.", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"),
    "B": ("####.", "#...#", "#...#", "####.", "#...#", "#...#", "####."),
    "C": (".###.", "#...#", "#....", "#....", "#....", "#...#", ".###."),
    "D": ("####.", "#...#", "#...#", "#...#", "#...#", "#...#", "####."),
    "E": ("#####", "#....", "#....", "####.", "#....", "#....", "#####"),
    "F": ("#####", "#....", "#....", "####.", "#....", "#....", "#...."),
    "G": (".###.", "#...#", "#....", "#.###", "#...#", "#...#", ".###."),
    "H": ("#...#", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"),
    "I": (".###.", "..#..", "..#..", "..#..", "..#..", "..#..", ".###."),
    "J": ("..###", "...#.", "...#.", "...#.", "...#.", "#..#.", ".##.."),
    "K": ("#...#", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "#...#"),
    "L": ("#....", "#....", "#....", "#....", "#....", "#....", "#####"),
    "M": ("#...#", "##.##", "#.#.#", "#.#.#", "#...#", "#...#", "#...#"),
    "N": ("#...#", "#...#", "##..#", "#.#.#", "#..##", "#...#", "#...#"),
    "O": (".###.", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."),
    "P": ("####.", "#...#", "#...#", "####.", "#....", "#....", "#...."),
    "Q": (".###.", "#...#", "#...#", "#...#", "#.#.#", "#..#.", ".##.#"),
    "R": ("####.", "#...#", "#...#", "####.", "#.#..", "#..#.", "#...#"),
    "S": (".####", "#....", "#....", ".###.", "....#", "....#", "####."),
    "T": ("#####", "..#..", "..#..", "..#..", "..#..", "..#..", "..#.."),
    "U": ("#...#", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."),
    "V": ("#...#", "#...#", "#...#", "#...#", "#...#", ".#.#.", "..#.."),
    "W": ("#...#", "#...#", "#...#", "#.#.#", "#.#.#", "#.#.#", ".#.#."),
    "X": ("#...#", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "#...#"),
    "Y": ("#...#", "#...#", ".#.#.", "..#..", "..#..", "..#..", "..#.."),
    "Z": ("#####", "....#", "...#.", "..#..", ".#...", "#....", "#####"),
    "_": (".....", ".....", ".....", ".....", ".....", ".....", "#####"),
    " ": (".....",) * 7,
}
#: the font: character -> boolean array of shape (7, 5).
FONT: dict[str, np.ndarray] = {
    ch: np.array([[c == "#" for c in row] for row in rows], dtype=bool)
    for ch, rows in _FONT_ROWS.items()
}


def glyph(ch: str) -> np.ndarray:
    """The 7 x 5 bitmap of one character (capital letters, ``_`` and space).

    Raises:
        KeyError: the font has no such character.

    Example:
        >>> glyph("T")[0].tolist()
        [True, True, True, True, True]
    """
    return FONT[ch]


def text_width(text: str, scale: int = 1) -> int:
    """Width in pixels of ``text`` drawn by :func:`draw_text` (one column between letters)."""
    return max(0, len(text) * 6 - 1) * scale


def draw_text(
    img: np.ndarray, text: str, top: int, left: int, ink: Sequence[int], scale: int = 1
) -> None:
    """Write ``text`` (capital letters) into ``img`` in place, its top-left corner at (top, left).

    Characters are 5 x 7 pixels (times ``scale``), one column apart; what falls outside the
    picture is cut off.

    Example:
        >>> img = np.zeros((9, 13, 3), dtype=np.uint8)
        >>> draw_text(img, "HI", 1, 1, ink=(255, 255, 255))
        >>> int(img[..., 0].astype(bool).sum())                 # H: 17 pixels, I: 11
        28
    """
    h, w = img.shape[:2]
    for i, ch in enumerate(text.upper()):
        bitmap = np.kron(glyph(ch), np.ones((scale, scale), dtype=bool))
        r0, c0 = top, left + i * 6 * scale
        r1, c1 = min(r0 + bitmap.shape[0], h), min(c0 + bitmap.shape[1], w)
        if r0 >= h or c0 >= w or r1 <= 0 or c1 <= 0:
            continue
        region = img[max(r0, 0):r1, max(c0, 0):c1]
        region[bitmap[max(0, -r0):r1 - r0, max(0, -c0):c1 - c0]] = ink
