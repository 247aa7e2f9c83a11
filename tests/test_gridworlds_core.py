"""gridworlds.core: one render_mode wording for every world and task, and the bitmap font."""

from __future__ import annotations

import re
import warnings

import gymnasium
import numpy as np
import pytest

import gridworlds
from gridworlds.core import (
    FONT,
    InvalidStateError,
    check_cell,
    check_render_mode,
    draw_text,
    glyph,
    text_width,
)

IDS = list(gridworlds.ENV_IDS)
WORDING = re.compile(
    r"^(?P<owner>\w+): unsupported render_mode 'human_please'; choose ('\w+', )*'\w+' or None$")


@pytest.mark.parametrize("env_id", IDS)
def test_an_unsupported_render_mode_is_refused_with_one_wording(env_id):
    with pytest.raises(ValueError) as info:
        gymnasium.make(env_id, render_mode="human_please", disable_env_checker=True)
    assert WORDING.match(str(info.value)), str(info.value)
    modes = gymnasium.spec(env_id).make().unwrapped.metadata["render_modes"]
    assert all(repr(m) in str(info.value) for m in modes)


@pytest.mark.parametrize("env_id", IDS)
def test_render_without_a_mode_warns_with_one_wording(env_id):
    env = gymnasium.make(env_id, disable_env_checker=True)
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert env.render() is None
    messages = [str(w.message) for w in caught]
    assert any(re.search(r"\w+\.render\(\) called without a render_mode; create the env with "
                         r"render_mode='\w+'( or '\w+')*", m) for m in messages), messages


@pytest.mark.parametrize("mode", [None, "ansi", "rgb_array"])
def test_check_render_mode_returns_a_declared_mode(mode):
    assert check_render_mode(mode, {"render_modes": ["ansi", "rgb_array"]}, "X") == mode


def test_the_font_is_5_by_7_and_text_is_drawn_letter_by_letter():
    assert all(bitmap.shape == (7, 5) and bitmap.dtype == bool for bitmap in FONT.values())
    assert len({bitmap.tobytes() for bitmap in FONT.values()}) == len(FONT)
    img = np.zeros((20, text_width("AB", 2) + 4, 3), dtype=np.uint8)
    draw_text(img, "AB", 2, 2, ink=(255, 0, 0), scale=2)
    red = img[..., 0] == 255
    np.testing.assert_array_equal(red[2:16, 2:12], np.kron(glyph("A"), np.ones((2, 2), bool)))
    np.testing.assert_array_equal(red[2:16, 14:24], np.kron(glyph("B"), np.ones((2, 2), bool)))
    assert not red[:, 12:14].any()  # one blank column (times the scale) between letters
    draw_text(img, "ZZZZZZ", 15, 20, ink=(0, 255, 0))  # cut off at the edges, no error


# ----------------------------------------------------------------- check_cell

@pytest.mark.parametrize("obs", [
    np.array([3, 1]), np.array([3, 1], dtype=np.int8), np.array([3, 1], dtype=np.uint16),
    (3, 1), [3, 1], np.array([3.0, 1.0]), (np.int64(3), 1.0),
])
def test_check_cell_accepts_every_spelling_of_a_cell(obs):
    # the fast path (an integer array, a pair of ints) and the general one agree
    cell = check_cell(obs, (12, 9))
    assert cell == (3, 1) and all(type(v) is int for v in cell)


@pytest.mark.parametrize(("obs", "message"), [
    (np.array([12, 0]), r"\(12, 0\) is off the grid \(x in 0\.\.11, y in 0\.\.8\)"),
    (np.array([0, -1]), r"\(0, -1\) is off the grid"),
    ((0, 9), r"\(0, 9\) is off the grid"),
    (np.array([0.5, 1.0]), "integer cell coordinates"),
    (np.array([1, 2, 3]), r"shape \(2,\)"),
    (np.array([[1, 2]]), r"shape \(2,\)"),
    ("ab", "numbers"),
])
def test_check_cell_refuses_what_is_not_a_cell_on_the_grid(obs, message):
    with pytest.raises(InvalidStateError, match=message):
        check_cell(obs, (12, 9), "observation")
