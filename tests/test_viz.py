"""crm.viz: DOT text that cannot be injected, and drawings that stay legible in small axes."""

from __future__ import annotations

import io
import re
import struct

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from helpers import BounceCount, LeftThenRight  # noqa: E402

from crm.automaton import RewardMachine  # noqa: E402
from crm.viz import MAX_WIDTH, dot_quote, draw, edge_label, to_dot  # noqa: E402
from gridworlds.letter import LetterCountTask  # noqa: E402
from gridworlds.office import TASKS  # noqa: E402

NASTY = ['done"]; evil [label="x', "back\\slash\\", "two words", "line\nbreak", "{braces}",
         '"', "\\", "ends with \\"]


def _strings_are_closed(dot: str) -> bool:
    """Every line has its quoted strings closed: no quote left unmatched once escapes go."""
    for line in dot.splitlines():
        unescaped = re.sub(r"\\.", "", line)
        if unescaped.count('"') % 2:
            return False
    return True


def _statements(dot: str) -> list[str]:
    """The statements of the DOT text, with the quoted strings blanked out."""
    body = re.sub(r'"(?:[^"\\]|\\.)*"', '""', dot)
    return [s.strip() for s in body.splitlines() if s.strip()]


@pytest.mark.parametrize("name", NASTY)
def test_state_names_are_escaped_in_dot(name):
    machine = LeftThenRight()
    machine.state_names = {0: name, -1: name}
    dot = to_dot(machine)
    assert _strings_are_closed(dot)
    # the same statements as with plain names: nothing was injected
    plain = LeftThenRight()
    plain.state_names = {0: "a", -1: "b"}
    assert _statements(dot) == _statements(to_dot(plain))
    assert dot_quote(name) in dot


@pytest.mark.parametrize("name", ["My Machine", "digraph", "2fast", 'a"b'])
def test_machine_names_are_escaped_in_dot(name):
    cls = type(name, (RewardMachine,), {})
    machine = cls(state_transitions={0: {"A": -1, "NOT A": 0}},
                  reward_transitions={0: {"A": 1, "NOT A": 0}})
    first = to_dot(machine).splitlines()[0]
    assert first == f"digraph {dot_quote(name)} {{"


def test_callable_reward_names_are_escaped_in_dot():
    def bonus(s, a, s_prime):
        return 1.0

    bonus.__name__ = 'x"]; y [z="'
    machine = RewardMachine(state_transitions={0: {"A": -1, "NOT A": 0}},
                            reward_transitions={0: {"A": bonus, "NOT A": 0}})
    assert _strings_are_closed(to_dot(machine))


def chain(n):
    st = {u: {f"E{u}": u + 1 if u + 1 < n else -1, f"NOT E{u}": u} for u in range(n)}
    return RewardMachine(state_transitions=st,
                         reward_transitions={u: {f: 0 for f in row} for u, row in st.items()})


class LongNames(RewardMachine):
    state_names = {0: "waiting_for_the_coffee_machine", 1: "carrying hot coffee", -1: "done"}

    def _get_state_transitions(self):
        return {0: {"COFFEE": 1, "NOT COFFEE": 0}, 1: {"OFFICE": -1, "NOT OFFICE": 1}}

    def _get_reward_transitions(self):
        return {0: {"COFFEE": 0, "NOT COFFEE": 0}, 1: {"OFFICE": 1, "NOT OFFICE": 0}}


MACHINES = {**{name: cls for name, cls in TASKS.items()}, "LetterCount": LetterCountTask,
            "BounceCount": BounceCount, "chain12": lambda: chain(12), "LongNames": LongNames}


def _check_legible(ax):
    """Edge labels do not overlap each other, and state names stay inside their circles."""
    fig = ax.figure
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    circles = [p for p in ax.patches if type(p).__name__ == "Circle" and p.get_zorder() == 8]
    names = [t for t in ax.texts if t.get_zorder() == 10]
    labels = [t for t in ax.texts if t.get_zorder() == 7]
    key = [t for t in ax.texts if t.get_gid() == "edge-key"]
    assert len(names) == len(circles) > 0 and labels
    for i, a in enumerate(circles):
        for b in circles[i + 1:]:
            assert np.hypot(*(np.array(a.center) - b.center)) >= a.radius + b.radius, (
                "two states overlap")
    boxes = [t.get_window_extent(renderer) for t in labels + key + ax.texts[:1]]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1:]:
            overlap_w = min(a.x1, b.x1) - max(a.x0, b.x0)
            overlap_h = min(a.y1, b.y1) - max(a.y0, b.y0)
            assert overlap_w <= 0.5 or overlap_h <= 0.5, (
                "two edge labels (or key entries, or the title) overlap")
    figure = fig.bbox
    for box in boxes:  # nothing runs off the figure
        assert box.x0 >= figure.x0 - 0.5 and box.x1 <= figure.x1 + 0.5
        assert box.y0 >= figure.y0 - 0.5 and box.y1 <= figure.y1 + 0.5
    for text in names:
        box = text.get_window_extent(renderer)
        centre = ax.transData.transform(text.get_position())
        circle = min(circles, key=lambda c: np.hypot(*(np.array(c.center) - text.get_position())))
        radius = ax.transData.transform((circle.center[0] + circle.radius, circle.center[1]))[0] - (
            ax.transData.transform(circle.center)[0])
        corners = [(box.x0, box.y0), (box.x0, box.y1), (box.x1, box.y0), (box.x1, box.y1)]
        assert all(np.hypot(x - centre[0], y - centre[1]) <= radius + 0.5 for x, y in corners), (
            f"state name {text.get_text()!r} spills out of its circle")


@pytest.mark.parametrize("figsize", [(3, 2), (4, 3), (6, 1.5)])
@pytest.mark.parametrize("name", list(MACHINES))
def test_drawings_in_a_small_axes_keep_labels_apart_and_names_inside_circles(name, figsize):
    fig, ax = plt.subplots(figsize=figsize)
    draw(MACHINES[name](), ax=ax)
    _check_legible(ax)
    plt.close(fig)


@pytest.mark.parametrize("name", list(MACHINES))
def test_drawings_on_their_own_figure_are_legible(name):
    ax = draw(MACHINES[name]())
    _check_legible(ax)
    assert all(t.get_fontsize() >= 8 for t in ax.texts)  # nothing shrinks on its own figure
    plt.close(ax.figure)


def test_long_machines_wrap_into_rows():
    ax = draw(chain(12))
    width, height = ax.figure.get_size_inches()
    assert width <= MAX_WIDTH + 0.5 and width / height < 6
    ys = {round(p.center[1], 3) for p in ax.patches if type(p).__name__ == "Circle"}
    assert len(ys) >= 2  # states on more than one row
    plt.close(ax.figure)


@pytest.mark.parametrize("name", list(TASKS))
def test_office_tasks_fit_a_book_column(name):
    """At 100 dpi a book column is about 7-9 inches: the tasks are drawn near that, not 14+."""
    ax = draw(TASKS[name]())
    width, _ = ax.figure.get_size_inches()
    assert width <= 11.5, f"{name} is {width:.1f} inches wide"
    assert all("\n" in t.get_text() or len(t.get_text()) <= 40
               for t in ax.texts if t.get_zorder() == 7), "a long edge label is not broken"
    if name == "Patrol":  # five columns: two rows
        ys = {round(p.center[1], 3) for p in ax.patches if type(p).__name__ == "Circle"
              and p.get_zorder() == 8}
        assert len(ys) >= 3
    plt.close(ax.figure)


def test_a_max_width_breaks_labels_until_a_larger_font_fits():
    """PuckCountCRM (chapter 08) at 10 pt fits the book's 6.8 inches, labels not shrunk."""
    from gridworlds.puck import PuckCountCRM

    wide = draw(PuckCountCRM(n=10), fontsize=10)
    assert wide.figure.get_size_inches()[0] > 6.8  # too wide as it is
    ax = draw(PuckCountCRM(n=10), fontsize=10, max_width=6.8)
    assert ax.figure.get_size_inches()[0] <= 6.8
    _check_legible(ax)
    labels = [t for t in ax.texts if t.get_zorder() == 7]
    assert all(t.get_fontsize() == 10 for t in labels)
    assert "T_1 / (Z,-)\n| r = 10" in [t.get_text() for t in labels]
    plt.close("all")


def count_up_down(k):
    """Chapter 04's A^n B C^n recogniser for n <= k: two sinks (accept, reject), fed by
    different states."""
    st = {i: {"A": min(i + 1, k), "B": k + i if i else -1, "C": -2, "TRUE": i}
          for i in range(k + 1)}
    st |= {k + j: {"C": k + j - 1 if j > 1 else -1, "A": -2, "B": -2, "TRUE": k + j}
           for j in range(1, k + 1)}
    rt = {u: {f: 1.0 if v == -1 else 0.0 for f, v in row.items()} for u, row in st.items()}
    return RewardMachine(state_transitions=st, reward_transitions=rt)


def test_sinks_of_a_wrapped_machine_are_side_by_side():
    """Wrapped into bands, the two sinks of chapter 04's machine once landed on each other."""
    ax = draw(count_up_down(2), fontsize=8, max_width=6.6)
    assert ax.figure.get_size_inches()[0] <= 6.6
    _check_legible(ax)
    plt.close("all")


@pytest.mark.parametrize("name", list(MACHINES))
def test_a_max_width_that_fits_changes_nothing_and_any_max_width_stays_legible(name):
    plain = draw(MACHINES[name]())
    width, _ = plain.figure.get_size_inches()
    same = draw(MACHINES[name](), max_width=width + 0.01)
    assert [t.get_text() for t in same.texts] == [t.get_text() for t in plain.texts]
    assert np.allclose(same.figure.get_size_inches(), plain.figure.get_size_inches())
    narrow = draw(MACHINES[name](), fontsize=10, max_width=6.8)
    _check_legible(narrow)
    unlimited = draw(MACHINES[name](), fontsize=10)
    assert narrow.figure.get_size_inches()[0] <= unlimited.figure.get_size_inches()[0]
    plt.close("all")


def _check_key(machine, ax):
    """Every arrow is tagged, the key lists every tag once, with every edge's label."""
    tags = [t.get_text() for t in ax.texts if t.get_zorder() == 7]
    key = [t for t in ax.texts if t.get_gid() == "edge-key"]
    listed = [t.get_text() for t in key if t.get_fontweight() == "bold"]
    entries = [" ".join(t.get_text().split()) for t in key if t.get_fontweight() != "bold"]
    assert len(listed) == len(set(listed)) == len(entries), "a tag is listed twice"
    assert set(listed) == set(tags), "a tag on the diagram is not in the key, or vice versa"
    assert all(len(tag) <= 2 for tag in tags)
    arrows = [p for p in ax.patches if type(p).__name__ == "FancyArrowPatch"]
    shared = sum(1 for t in ax.texts if t.get_zorder() == 7 and t.get_color() == "#990000")
    assert len(tags) >= len(arrows) - 1 - len(machine.nonterminal_states) * shared, (
        "an arrow without a tag")  # arrows into a sink share its note; the entry arrow
    text = " ".join(entries)
    for u in machine.nonterminal_states:
        for e in machine.edges[u]:
            assert edge_label(e) in text, f"{edge_label(e)!r} is not in the key"


@pytest.mark.parametrize("name", list(MACHINES))
def test_an_edge_key_fits_the_book_column_at_a_readable_size(name):
    """Tags on the arrows, labels in a key beneath: 688 px at 100 dpi, text >= 10 px."""
    machine = MACHINES[name]()
    ax = draw(machine, fontsize=8, max_width=6.6, edge_key=True)
    fig = ax.figure
    assert fig.get_size_inches()[0] <= 6.6
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100, bbox_inches="tight")  # as the inline backend
    assert struct.unpack(">I", buffer.getvalue()[16:20])[0] <= 688
    assert all(t.get_fontsize() * 100 / 72 >= 10 for t in ax.texts)
    _check_legible(ax)
    _check_key(machine, ax)
    plt.close("all")


@pytest.mark.parametrize("name", list(TASKS))
def test_a_max_width_no_label_breaking_meets_falls_back_to_an_edge_key(name):
    """The office tasks' labels cannot break enough for 6.6 inches: the key is automatic."""
    machine = TASKS[name]()
    assert draw(machine, fontsize=8, max_width=6.6, edge_key=False).figure.get_size_inches()[
        0] > 6.6
    ax = draw(machine, fontsize=8, max_width=6.6)
    assert ax.figure.get_size_inches()[0] <= 6.6
    _check_key(machine, ax)
    plain = draw(machine, fontsize=8)
    assert not [t for t in plain.texts if t.get_gid() == "edge-key"]  # only when asked for
    plt.close("all")


@pytest.mark.parametrize("name", ["CoffeeMail", "LetterCount"])
def test_an_edge_key_in_a_small_axes_stays_legible(name):
    fig, ax = plt.subplots(figsize=(4, 3))
    draw(MACHINES[name](), ax=ax, edge_key=True)
    _check_legible(ax)
    _check_key(MACHINES[name](), ax)
    plt.close(fig)


def _arrows_through_loop_labels(ax) -> list[str]:
    """The loop labels (or tags) that an arrow between two states runs through."""
    fig = ax.figure
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    loop_labels = [t for t in ax.texts if t.get_zorder() == 7 and t.get_color() == "#7f3f00"]
    edges = [p for p in ax.patches if type(p).__name__ == "FancyArrowPatch"
             and matplotlib.colors.to_hex(p.get_edgecolor()) in ("#38761d", "#cc4125")]
    crossed = []
    for text in loop_labels:
        box = text.get_window_extent(renderer)
        for arrow in edges:
            points = arrow.get_transform().transform(
                arrow.get_path().interpolated(50).vertices)
            if any(box.x0 < x < box.x1 and box.y0 < y < box.y1 for x, y in points):
                crossed.append(text.get_text())
    return crossed


@pytest.mark.parametrize("name", list(MACHINES))
@pytest.mark.parametrize("edge_key", [False, True])
def test_no_arrow_runs_through_a_self_loop_label(name, edge_key):
    """A state with an edge down to a failure sink keeps its self-loop above (CoffeeMail's
    u_2 once had its loop below, its tag on the arrow to the sink)."""
    ax = draw(MACHINES[name](), fontsize=8, max_width=6.6 if edge_key else None,
              edge_key=edge_key)
    assert not _arrows_through_loop_labels(ax)
    plt.close("all")


class KeyDoorGoal(RewardMachine):
    """Chapter 11's MiniGrid DoorKey task: a chain of four columns with long state names."""

    state_names = {0: "no key", 1: "key", 2: "door open", -1: "done"}

    def _get_state_transitions(self):
        return {0: {"KEY": 1, "NOT KEY": 0}, 1: {"DOOR": 2, "NOT DOOR": 1},
                2: {"GOAL": -1, "NOT GOAL": 2}}

    def _get_reward_transitions(self):
        return {0: {"KEY": 0, "NOT KEY": 0}, 1: {"DOOR": 0, "NOT DOOR": 0},
                2: {"GOAL": 1, "NOT GOAL": 0}}


def test_a_chain_too_wide_even_with_a_key_wraps_into_two_rows():
    """At 9 points its tagged drawing is 7.4 inches wide: two rows, the labels on the arrows."""
    assert draw(KeyDoorGoal(), fontsize=9, max_width=6.6,
                edge_key=True).figure.get_size_inches()[0] > 6.6
    ax = draw(KeyDoorGoal(), fontsize=9, max_width=6.6)
    assert ax.figure.get_size_inches()[0] <= 6.6
    assert not [t for t in ax.texts if t.get_gid() == "edge-key"]
    assert "NOT DOOR | r = 0" in [t.get_text() for t in ax.texts]
    ys = {round(p.center[1], 3) for p in ax.patches if type(p).__name__ == "Circle"}
    assert len(ys) >= 2  # states on two rows
    _check_legible(ax)
    small = draw(KeyDoorGoal(), fontsize=7.5, max_width=6.6)  # the key fits: it stays
    assert [t for t in small.texts if t.get_gid() == "edge-key"]
    plt.close("all")


#: a phone's screen width (CSS px): a figure shown there is shrunk to about this width
PHONE_WIDTH = 390
#: the smallest text (CSS px) a reader can read without zooming
READABLE_PX = 11


def _smallest_text_px_at(fig, shown_width: int = PHONE_WIDTH) -> float:
    """The smallest text of a figure, in pixels, once the figure is shown ``shown_width`` px
    wide (the font in points at the figure's dpi, times the shrink)."""
    sizes = [t.get_fontsize() for t in fig.findobj(matplotlib.text.Text)
             if t.get_visible() and t.get_text().strip()]
    width_in = fig.get_size_inches()[0]
    # a point is 1/72 inch; the figure is width_in inches shown as shown_width pixels
    return min(sizes) / 72 * shown_width / width_in


def test_the_landing_figure_is_readable_on_a_phone():
    """The landing page's picture (scripts/build_book.py) keeps its machine's labels at its
    fontsize (no shrinking into an axes) and is narrow enough that, shown at a phone's
    width, its smallest text is still about 11 px."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "build_book.py"
    spec = importlib.util.spec_from_file_location("build_book_for_test", path)
    build_book = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build_book)
    fig = build_book.overview_figure()
    try:
        assert fig.get_size_inches()[0] <= 6.8  # the book's column at 100 dpi
        assert _smallest_text_px_at(fig) >= READABLE_PX, _smallest_text_px_at(fig)
        labels = [t for t in fig.findobj(matplotlib.text.Text) if "COFFEE" in t.get_text()]
        assert labels and all(t.get_fontsize() == build_book.OVERVIEW_FONTSIZE for t in labels)
    finally:
        plt.close(fig)


def test_a_drawing_without_axes_keeps_its_fontsize_at_a_max_width():
    """draw(max_width=w) without an ax never shrinks the text (it breaks labels, or moves them
    to the edge key): a chapter that draws a machine at fontsize f can compute what a phone
    shows, f / 72 * 390 / (figure width) px. Chapter 09 draws CoffeeMail so (its four
    columns and key make it about 6 inches wide whatever the max_width: 12 pt is 10.9 px)."""
    ax = draw(TASKS["CoffeeMail"](), fontsize=12, max_width=6.0)
    try:
        fig = ax.figure
        assert fig.get_size_inches()[0] <= 6.0 + 1e-9
        assert min(t.get_fontsize() for t in ax.texts) >= 12
        assert _smallest_text_px_at(fig) >= READABLE_PX - 0.2
    finally:
        plt.close(ax.figure)
