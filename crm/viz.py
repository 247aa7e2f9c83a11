"""Drawing machines: Graphviz DOT text, and a matplotlib picture that needs no system package.

>>> from crm.automaton import RewardMachine
>>> rm = RewardMachine(
...     state_transitions={0: {"A": 1, "NOT A": 0}, 1: {"B": -1, "NOT B": 1}},
...     reward_transitions={0: {"A": 0, "NOT A": 0}, 1: {"B": 1, "NOT B": 0}},
... )
>>> print(to_dot(rm).splitlines()[0])
digraph RewardMachine {
>>> fig = draw(rm).figure   # a matplotlib Axes; shown inline in notebooks
"""

from __future__ import annotations

from collections import Counter, defaultdict
from typing import Any, NamedTuple

import numpy as np

from crm.automaton.machine import Edge, Machine


def state_label(machine: Machine, u: int, tex: bool = False) -> str:
    """A state's name in drawings: ``machine.state_names[u]`` if given, else ``u_<id>``.

    The terminal state ``-1`` is ``u_F`` unless named.

    Args:
        machine: the machine the state belongs to.
        u: the state id.
        tex: write the default name as matplotlib mathtext (``$u_{0}$``).

    Example:
        >>> from crm.automaton import RewardMachine
        >>> rm = RewardMachine(
        ...     state_transitions={0: {"A": 1, "NOT A": 0}, 1: {"B": -1, "NOT B": 1}},
        ...     reward_transitions={0: {"A": 0, "NOT A": 0}, 1: {"B": 1, "NOT B": 0}},
        ... )
        >>> state_label(rm, 0), state_label(rm, 0, tex=True), state_label(rm, -1)
        ('u_0', '$u_{0}$', 'u_F')
        >>> rm.state_names = {-1: "done"}
        >>> state_label(rm, -1)
        'done'
    """
    names = getattr(machine, "state_names", None) or {}
    if u in names:
        return str(names[u])
    if u == -1:
        return "u_F"
    return f"$u_{{{u}}}$" if tex else f"u_{u}"


def _reward_text(edge: Edge) -> str:
    if callable(edge.reward):
        return getattr(edge.reward, "__name__", type(edge.reward).__name__)
    value = edge.reward
    return f"{value:g}"


def edge_label(edge: Edge) -> str:
    """``formula | counter update | reward`` of one edge, as drawn.

    An all-zero counter update is left out; a callable reward is shown by its name.

    Example:
        >>> from crm.automaton import CountingRewardMachine
        >>> crm = CountingRewardMachine(
        ...     state_transitions={0: {"A / (-)": 0, "B / (Z)": -1, "/ (-)": 0}},
        ...     counter_updates={0: {"A / (-)": (1,), "B / (Z)": (0,), "/ (-)": (0,)}},
        ...     reward_transitions={0: {"A / (-)": 0, "B / (Z)": 1, "/ (-)": 0}},
        ... )
        >>> for edge in crm.edges[0]:
        ...     print(edge_label(edge))
        A / (-) | c += (+1) | r = 0
        B / (Z) | r = 1
        / (-) | r = 0
    """
    parts = [str(edge.formula)]
    if edge.update and any(edge.update):
        parts.append("c += (" + ",".join(f"{d:+d}" for d in edge.update) + ")")
    parts.append("r = " + _reward_text(edge))
    return " | ".join(parts)


def _grouped(machine: Machine) -> dict[tuple[int, int], list[Edge]]:
    groups: dict[tuple[int, int], list[Edge]] = defaultdict(list)
    for u in machine.nonterminal_states:
        for e in machine.edges[u]:
            groups[(u, e.target)].append(e)
    return groups


_DOT_KEYWORDS = frozenset({"graph", "digraph", "node", "edge", "strict", "subgraph"})


def dot_quote(text: str) -> str:
    r"""``text`` as a quoted DOT string: backslashes, quotes and newlines escaped.

    A state or machine name can therefore never end the string early and inject DOT.

    Example:
        >>> print(dot_quote('say "hi" \\'))
        "say \"hi\" \\"
    """
    escaped = (str(text).replace("\\", "\\\\").replace('"', '\\"')
               .replace("\n", "\\n").replace("\r", ""))
    return f'"{escaped}"'


def _dot_id(text: str) -> str:
    """A DOT identifier: as is when it is a plain name, quoted otherwise."""
    plain = text.isascii() and text.replace("_", "a").isalnum() and not text[:1].isdigit()
    return text if plain and text.lower() not in _DOT_KEYWORDS else dot_quote(text)


def to_dot(machine: Machine) -> str:
    """Graphviz DOT source: terminal states are double circles, ``u_0`` has an entry arrow.

    Render it with Graphviz (``dot -Tpng``) or any DOT viewer; :func:`draw` needs no system
    package. State names, edge labels and the machine's name are escaped (:func:`dot_quote`).

    Example:
        >>> from crm.automaton import RewardMachine
        >>> rm = RewardMachine(
        ...     state_transitions={0: {"A": 1, "NOT A": 0}, 1: {"B": -1, "NOT B": 1}},
        ...     reward_transitions={0: {"A": 0, "NOT A": 0}, 1: {"B": 1, "NOT B": 0}},
        ... )
        >>> print(to_dot(rm))
        digraph RewardMachine {
          rankdir=LR;
          node [shape=circle];
          __start [shape=point, label=""];
          "0" [label="u_0", shape=circle];
          "1" [label="u_1", shape=circle];
          "-1" [label="u_F", shape=doublecircle];
          __start -> "0";
          "0" -> "1" [label="A | r = 0"];
          "0" -> "0" [label="NOT A | r = 0"];
          "1" -> "-1" [label="B | r = 1"];
          "1" -> "1" [label="NOT B | r = 0"];
        }
        >>> rm.state_names = {-1: 'done"]; evil [label="x'}
        >>> print([line for line in to_dot(rm).splitlines() if line.startswith('  "-1" [')][0])
          "-1" [label="done\\"]; evil [label=\\"x", shape=doublecircle];
    """
    lines = [
        f"digraph {_dot_id(type(machine).__name__)} {{",
        "  rankdir=LR;",
        "  node [shape=circle];",
        '  __start [shape=point, label=""];',
    ]
    for u in machine.states:
        shape = "doublecircle" if machine.is_terminal(u) else "circle"
        lines.append(f'  "{u}" [label={dot_quote(state_label(machine, u))}, shape={shape}];')
    lines.append(f'  __start -> "{machine.u_0}";')
    for (u, v), edges in _grouped(machine).items():
        label = dot_quote("\n".join(edge_label(e) for e in edges))
        lines.append(f'  "{u}" -> "{v}" [label={label}];')
    lines.append("}")
    return "\n".join(lines)


R = 0.28  # smallest state radius, inches
PAD = 0.12  # space around label boxes, inches
#: widest (inches) a drawing made without an ``ax`` grows before a long machine wraps into
#: bands: about a book or notebook column at 100 dpi, so labels stay readable there.
MAX_WIDTH = 9.0
_NAME_WIDTH = 0.9  # state names wider than this (inches) are broken over several lines
_LABEL_WIDTH = 1.5  # edge-label lines wider than this (inches) break before AND / OR / |
#: narrower line widths (inches) tried, in turn, by a drawing given a ``max_width`` it exceeds
_NARROWER_LABELS = (1.2, 0.9, 0.6)


def _wrap_label(line: str, fontsize: float, width: float = _LABEL_WIDTH) -> str:
    """Break a long edge label before its ``AND``, ``OR`` and ``|`` (continuations indented)."""
    import re

    words = re.split(r" (?=(?:AND|OR|\|) )", line)
    if len(words) == 1 or _measure([line], fontsize)[line][0] <= width:
        return line
    out, current = [], words[0]
    for word in words[1:]:
        candidate = f"{current} {word}"
        if _measure([candidate], fontsize)[candidate][0] > width:
            out.append(current)
            current = word
        else:
            current = candidate
    return "\n".join(out + [current])


def _measure(texts, fontsize):
    import matplotlib.pyplot as plt

    fig = plt.figure()
    # the Agg canvases (every backend that draws to a file) have get_renderer, but matplotlib's
    # stubs declare the figure's canvas as FigureCanvasBase, which does not
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    sizes = {}
    for s in texts:
        t = fig.text(0, 0, s, fontsize=fontsize, bbox=dict(pad=2, boxstyle="round"))
        bb = t.get_window_extent(renderer)
        sizes[s] = (bb.width / fig.dpi, bb.height / fig.dpi)
    plt.close(fig)
    return sizes


def _depths(machine):
    """Longest-path layering of the non-terminal states, ignoring loops and back edges."""
    succ = {
        u: [
            e.target
            for e in machine.edges[u]
            if e.target != u and not machine.is_terminal(e.target)
        ]
        for u in machine.nonterminal_states
    }
    order, state, back = [], {}, set()
    # depth-first search (iterative: machines may be long): back edges, a topological order
    for root in [machine.u_0] + machine.nonterminal_states:
        if root in state:
            continue
        state[root] = "open"
        stack = [(root, iter(succ[root]))]
        while stack:
            u, children = stack[-1]
            for v in children:
                if state.get(v) == "open":
                    back.add((u, v))
                elif v not in state:
                    state[v] = "open"
                    stack.append((v, iter(succ[v])))
                    break
            else:
                state[u] = "done"
                order.append(u)
                stack.pop()
    depth = {u: 0 for u in machine.nonterminal_states}
    for u in reversed(order):
        for v in succ[u]:
            if (u, v) not in back:
                depth[v] = max(depth[v], depth[u] + 1)
    return depth


def _overlap(a, b, margin: float) -> bool:
    """Whether boxes ``(x0, y0, x1, y1)`` overlap, or come closer than ``margin``."""
    return not (a[2] + margin < b[0] or b[2] + margin < a[0] or a[3] + margin < b[1]
                or b[3] + margin < a[1])


class _Drawn(NamedTuple):
    """One arrow of the drawing and its label, as the layout places them."""

    kind: str  # "loop" (a self-loop), "edge", or "note" (a sink's shared label)
    u: int
    v: int
    rad: float | None  # an edge's arc3 curvature; None for loops and notes
    anchor: np.ndarray | None  # the label's centre; None until placed, or if unlabelled
    text: str | None  # the label; None where a sink's note carries it


def _bezier(p0, c, p2, t):
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * c + t**2 * p2


def _control(p0, p2, rad):
    # matplotlib's arc3: control point = midpoint + rad * (rotated vector p0->p2)
    d = p2 - p0
    return (p0 + p2) / 2 + rad * np.array([d[1], -d[0]])


def _clear(p0, c, p2, others, margin, radius, boxes=()):
    for t in np.linspace(0.05, 0.95, 40):
        q = _bezier(p0, c, p2, t)
        for o in others:
            if np.hypot(*(q - o)) < radius + margin:
                return False
        for b in boxes:
            if b[0] < q[0] < b[2] and b[1] < q[1] < b[3]:
                return False
    return True


def _wrap_name(name: str, width: float, measure) -> str:
    """Break a long state name at spaces (or underscores) so that it fits a circle."""
    if "$" in name or measure(name)[0] <= width:
        return name
    sep = " " if " " in name else "_"
    lines, line = [], ""
    for word in name.split(sep):
        candidate = f"{line}{sep}{word}" if line else word
        if line and measure(candidate)[0] > width:
            lines.append(line if sep == " " else line + sep)
            line = word
        else:
            line = candidate
    lines.append(line)
    return "\n".join(lines)


def _layout(machine, groups, texts, size, names, name_size, bands):
    """Positions of states and labels (in inches, at scale 1) for a given number of bands."""
    # the names fit inside the inner ring of a terminal state (at 0.85 of the radius)
    radius = max([R] + [(np.hypot(w, h) / 2 + 0.03) / 0.85 for w, h in name_size.values()])
    depth = _depths(machine)
    n_cols = max(depth.values()) + 1
    sources = defaultdict(set)
    for u, v in groups:
        if u != v:
            sources[v].add(u)
    terminals = machine.terminal_states
    sinks = [t for t in terminals if len(sources[t]) > 1]
    finals = [t for t in terminals if t not in sinks]
    for t in finals:
        depth[t] = n_cols
    columns = defaultdict(list)
    for u in machine.nonterminal_states + finals:
        columns[depth[u]].append(u)
    n_cols = max(columns) + 1

    # loop label sizes per state
    loop = {u: size[texts[(u, u)]] if (u, u) in texts else (0.0, 0.0) for u in machine.states}
    # row height: two states of a column, the lower one's loop label above it, and an edge
    # label passing between them at mid-height, all apart
    edge_h = max([size[t][1] for (u, v), t in texts.items() if u != v] + [0.0])
    row_h = max([2 * radius + 0.64 + 2 * h + 2 * PAD for (w, h) in loop.values()] + [1.2]) + edge_h

    # column gaps from the labels that must fit in them
    gaps = []
    for k in range(n_cols - 1):
        need = max(1.0, 2 * radius + 0.45)
        for a in columns[k]:
            for b in columns[k + 1]:
                need = max(need, (loop[a][0] + loop[b][0]) / 2 + PAD)
        for (u, v), s in texts.items():
            if u != v and depth.get(u) == k and depth.get(v) == k + 1:
                need = max(need, size[s][0] + 2 * radius + 0.6)
        gaps.append(need)
    pos = {}
    side = dict.fromkeys(machine.states, 1)  # self-loops above (1) or below (-1) their state
    if bands == 1:
        xs = np.concatenate([[0.0], np.cumsum(gaps)])
        for k, members in columns.items():
            for i, u in enumerate(members):
                pos[u] = np.array([xs[k], -row_h * (i - (len(members) - 1) / 2)])
                if i > (len(members) - 1) / 2:  # the lower half of a column: loops below
                    side[u] = -1
    else:  # a snake: band b runs left to right when b is even, right to left when odd
        per_band = -(-n_cols // bands)
        gap = max(gaps)
        tallest = max(len(m) for m in columns.values())
        band_h = row_h * tallest + max(h for _, h in loop.values()) + edge_h + 0.4
        for k, members in columns.items():
            band, j = divmod(k, per_band)
            x = (j if band % 2 == 0 else per_band - 1 - j) * gap
            for i, u in enumerate(members):
                pos[u] = np.array([x, -band * band_h - row_h * (i - (len(members) - 1) / 2)])
                if band > 0 and j == 0:  # the turn from the band above arrives on top
                    side[u] = -1
    bottom = min(p[1] for p in pos.values())
    apart = 2 * radius + 0.45  # sinks side by side, never on top of each other
    for j, t in enumerate(sinks):
        x = np.mean([pos[s][0] for s in sources[t]]) + j * 1.2
        placed_xs = [pos[s][0] for s in sinks[:j]]
        if any(abs(x - p) < apart for p in placed_xs):
            x = max(placed_xs) + apart
        pos[t] = np.array([x, bottom - row_h])

    # a self-loop moves to the other side of its state where fewer arrows leave or enter
    # there steeply (within 50 degrees of the vertical): not below a state whose edge drops
    # to a failure sink, where the arrow would cross the loop and its label
    def steep(u, up):
        cost = 0.0
        for a, b in groups:
            if a != b and u in (a, b):
                d = pos[b if a == u else a] - pos[u]
                cosine = up * d[1] / np.hypot(*d)
                cost += cosine if cosine > np.cos(np.radians(50)) else 0.0
        return cost

    for u in pos:
        if (u, u) in texts and steep(u, -side[u]) < steep(u, side[u]):
            side[u] = -side[u]

    # a sink whose incoming edges all carry the same label gets that label once, by the sink
    shared = {}
    for t in sinks:
        labels = {texts[(u, t)] for u in sources[t]}
        if len(labels) == 1:
            shared[t] = labels.pop()

    # geometry of every edge: control point of its quadratic Bezier, label anchor
    placed = []  # label boxes (x0, y0, x1, y1)
    loop_boxes = {}
    drawn: list[_Drawn] = []
    # the self-loops first: every edge's arc then knows every loop label it must avoid
    loop_anchors = {}
    for (u, v), s in texts.items():
        if u == v:
            w, h = size[s]
            anchor = loop_anchors[u] = pos[u] + np.array([0, side[u] * (radius + 0.32 + h / 2)])
            placed.append(
                (anchor[0] - w / 2, anchor[1] - h / 2, anchor[0] + w / 2, anchor[1] + h / 2)
            )
            loop_boxes[u] = placed[-1]
    for (u, v), s in texts.items():
        if u == v:
            drawn.append(_Drawn("loop", u, v, None, loop_anchors[u], s))
            continue
        p0, p2 = pos[u], pos[v]
        others = [pos[x] for x in pos if x not in (u, v)]
        back = (v, u) in texts
        choices = ([0.12, 0.25] if back else [0.0]) + [
            r * sgn for r in (0.15, 0.25, 0.35, 0.5) for sgn in (1, -1)
        ]
        loops = list(loop_boxes.values())  # its own states' loops too

        def clear(r, boxes, p0=p0, p2=p2, others=others, back=back):
            return (not back or r > 0) and _clear(p0, _control(p0, p2, r), p2, others, 0.15,
                                                  radius, boxes)

        arc = next((r for r in choices if clear(r, loops)),
                   next((r for r in choices if clear(r, ())), choices[-1]))
        drawn.append(_Drawn("edge", u, v, arc, None, None if v in shared else s))
    # place labels of edges, nudging along the curve to avoid overlaps
    final: list[_Drawn] = []
    for t, s in shared.items():
        w, h = size[s]
        anchor = pos[t] + np.array([radius + 0.15 + w / 2, 0.0])
        final.append(
            _Drawn(
                "note",
                t,
                t,
                None,
                anchor,
                f"{s}\n(from every state)"
                if len(sources[t]) == len(machine.nonterminal_states)
                else s,
            )
        )
        placed.append((anchor[0] - w / 2, anchor[1] - h / 2, anchor[0] + w / 2, anchor[1] + h / 2))
    circles = list(pos.values())
    for kind, u, v, rad, anchor, s in drawn:
        if s is None:
            final.append(_Drawn(kind, u, v, rad, None, None))
            continue
        w, h = size[s]
        if kind == "edge":
            p0, p2 = pos[u], pos[v]
            c = _control(p0, p2, rad)
            best: tuple[int, np.ndarray, tuple[float, float, float, float]] | None = None
            for t in (0.5, 0.45, 0.55, 0.4, 0.6, 0.35, 0.65, 0.3, 0.7, 0.25, 0.75, 0.2, 0.8):
                q = _bezier(p0, c, p2, t)
                box = (q[0] - w / 2, q[1] - h / 2, q[0] + w / 2, q[1] + h / 2)
                # an overlap costs 10; a label within PAD of another (touching) costs 1
                hits = sum(
                    10 * _overlap(box, b, 0.0) + (_overlap(box, b, PAD) and not
                                                  _overlap(box, b, 0.0))
                    for b in placed
                )
                hits += 10 * sum(np.hypot(*(np.clip(p, box[:2], box[2:]) - p)) < radius
                                 for p in circles)
                if best is None or hits < best[0]:
                    best = (hits, q, box)
                if hits == 0:
                    break
            assert best is not None  # the loop over t runs at least once
            anchor = best[1]
            placed.append(best[2])
        final.append(_Drawn(kind, u, v, rad, anchor, s))

    boxes = placed + [(p[0] - radius, p[1] - radius, p[0] + radius, p[1] + radius)
                      for p in pos.values()]
    bounds = (
        min(b[0] for b in boxes) - 0.9,
        max(b[2] for b in boxes) + 0.3,
        min(b[1] for b in boxes) - 0.3,
        max(b[3] for b in boxes) + 0.45,
    )
    return {"pos": pos, "final": final, "shared": shared, "bounds": bounds, "radius": radius,
            "side": side}


_KEY_TAG = 0.28  # width (inches, at 8 points) kept for a tag before its label in the key
_KEY_GAP = 0.3  # space between the key's columns, inches


def _tag(i: int) -> str:
    """``a`` ... ``z``, then ``aa``, ``ab``, ...: the ``i``-th edge tag."""
    letters = ""
    i += 1
    while i:
        i, r = divmod(i - 1, 26)
        letters = chr(ord("a") + r) + letters
    return letters


def _edge_tags(machine, groups) -> dict[tuple[int, int], str]:
    """A tag per group of parallel edges; groups with one label into a terminal share it
    (so a failure sink's shared label stays one note).
    """
    tags: dict[tuple[int, int], str] = {}
    seen: dict[Any, str] = {}
    for (u, v), es in groups.items():
        full = "\n".join(edge_label(e) for e in es)
        name = full if machine.is_terminal(v) else (u, v)
        if name not in seen:
            seen[name] = _tag(len(seen))
        tags[(u, v)] = seen[name]
    return tags


def _with_key(machine, groups, tags, layout, fontsize, limit):
    """The layout of a tagged drawing with its key beneath: the new layout (its bounds
    grown to hold the key, at most ``limit`` inches wide or the diagram's width, its sink
    notes reduced to their tags) and the key's entries ``(x, y, tag, text)``, placed
    top-left in inches.
    """
    entries: dict[str, list[str]] = {}
    sources: dict[str, set[int]] = defaultdict(set)
    for key, tag in tags.items():
        if tag not in entries:
            entries[tag] = [edge_label(e) for e in groups[key]]
        if key[0] != key[1]:
            sources[tag].add(key[0])
    every = len(machine.nonterminal_states)
    for tag in layout["shared"].values():
        if len(sources[tag]) == every and every > 1:
            entries[tag][-1] += " (from every state)"
    final = [d._replace(text=d.text.split("\n")[0]) if d.kind == "note" else d
             for d in layout["final"]]
    x0, x1, y0, y1 = layout["bounds"]
    tag_w = _KEY_TAG * fontsize / 8
    one_line = {tag: "\n".join(lines) for tag, lines in entries.items()}
    natural = max(w for w, _ in _measure(set(one_line.values()), fontsize).values()) + tag_w
    n_entries = len(entries)
    # as many columns of unbroken labels as the widest allowed figure holds; else the
    # labels break, in as many columns as the figure (the diagram's width) holds
    inner = max(x1 - x0, limit) - 0.3
    columns = range(min(4, n_entries), 0, -1)
    unbroken = [n for n in columns if n * natural + (n - 1) * _KEY_GAP <= inner]
    if unbroken:
        inner = max(x1 - x0 - 0.3, unbroken[0] * natural + (unbroken[0] - 1) * _KEY_GAP)
    for n_cols in columns:
        col_w = (inner - (n_cols - 1) * _KEY_GAP) / n_cols
        wrapped = {tag: "\n".join(_wrap_label(line, fontsize, col_w - tag_w) for line in lines)
                   for tag, lines in entries.items()}
        sizes = _measure(set(wrapped.values()), fontsize)
        if n_cols == 1 or all(sizes[t][0] <= col_w - tag_w for t in wrapped.values()):
            break
    grow = (inner + 0.3 - (x1 - x0)) / 2
    x0, x1 = x0 - grow, x1 + grow
    per_col = -(-n_entries // n_cols)
    top = y0 + 0.1
    bottom = top
    placed = []
    for i, (tag, text) in enumerate(wrapped.items()):
        col, row = divmod(i, per_col)
        if row == 0:
            y = top
        x = x0 + 0.15 + col * (col_w + _KEY_GAP)
        placed.append((x, y, tag, text))
        y -= sizes[text][1] + 0.03
        bottom = min(bottom, y)
    return {**layout, "final": final, "bounds": (x0, x1, bottom - 0.1, y1)}, placed


def _axes_inches(ax) -> tuple[float, float]:
    box = ax.get_position()
    width, height = ax.figure.get_size_inches()
    return box.width * width, box.height * height


def draw(
    machine: Machine,
    ax: Any = None,
    fontsize: float = 8.0,
    title: str | None = None,
    highlight: int | None = None,
    max_width: float | None = None,
    edge_key: bool | None = None,
) -> Any:
    """Draw the machine with matplotlib and return the ``Axes``.

    Every edge is labelled ``formula | counter update | reward``; parallel edges share one
    arrow with one line per formula. Columns follow the longest path from ``u_0``; a
    terminal reached from several states (a failure sink) sits below, with its shared label
    written once. ``highlight`` outlines one state (e.g. the current one).

    The layout is computed in inches from the measured labels, so labels do not overlap and
    state names stay inside their circles (long names are broken over lines and the circles
    grow to fit them). Drawn into a given ``ax`` that is smaller than the layout, the whole
    picture -- fonts and lines included -- is scaled down to fit, so it stays free of
    overlaps; a long machine is then wrapped into bands (a snake) when that fits the
    ``ax`` better. Without an ``ax``, long edge labels break before ``AND``/``OR``/``|`` and
    machines of five or more columns wider than :data:`MAX_WIDTH` inches wrap, so that the
    picture fits a notebook or book column at a readable size. A ``max_width`` replaces
    that limit and, where wrapping is not enough, breaks the edge labels at more of their
    ``AND``/``OR``/``|``, until the picture fits (or the labels can break no further): a
    larger ``fontsize`` then fits a page instead of being shrunk with the picture.

    Where even that is too wide (labels such as ``COFFEE AND NOT DECORATION`` cannot break
    further), the drawing switches to an *edge key*: each arrow (one per group of parallel
    edges) carries a short tag -- ``a``, ``b``, ... -- where its label would be, and the
    full labels are listed beneath the diagram (``a  COFFEE AND NOT DECORATION | r = 0``),
    in as many columns as fit and wrapped to the figure's width, at ``fontsize``.
    A chain of four columns (one state in each) that is too wide even with a key, at a
    large ``fontsize`` or with long state names, wraps into two rows of two columns
    instead, its labels on the arrows. ``edge_key=True`` asks for the key whatever the
    width; ``edge_key=False`` never uses it. The automatic switch happens only with a
    ``max_width`` and without an ``ax``, so a drawing made without either is unchanged.

    Args:
        machine: the machine to draw.
        ax: the ``Axes`` to draw in; by default a new figure sized to the machine.
        fontsize: size of the edge labels (state names are 2 points larger), before any
            scaling to fit ``ax``.
        title: the title; by default the machine's class name.
        highlight: a state id to outline in blue.
        max_width: without an ``ax``, the widest (inches) the figure may be (the book's
            688-pixel column takes 6.6 inches at 100 dpi, with the inline backend's
            padding). By default :data:`MAX_WIDTH`, with label lines broken only where
            wider than 1.5 inches.
        edge_key: tag the arrows and list their labels in a key beneath the diagram
            (``True``), never (``False``), or only where a ``max_width`` is not met
            otherwise (``None``, the default).

    Returns:
        the matplotlib ``Axes``.

    Example:
        >>> from crm.automaton import RewardMachine
        >>> rm = RewardMachine(
        ...     state_transitions={0: {"A": 1, "NOT A": 0}, 1: {"B": -1, "NOT B": 1}},
        ...     reward_transitions={0: {"A": 0, "NOT A": 0}, 1: {"B": 1, "NOT B": 0}},
        ... )
        >>> ax = draw(rm, title="A, then B", highlight=1)
        >>> texts = [text.get_text() for text in ax.texts]
        >>> texts[0], texts[1:5]                     # the title, then one label per edge
        ('A, then B', ['A | r = 0', 'NOT A | r = 0', 'B | r = 1', 'NOT B | r = 0'])
        >>> texts[5:]                                # the state names, as mathtext
        ['$u_{0}$', '$u_{1}$', '$u_F$']
        >>> import matplotlib.pyplot as plt
        >>> fig, small = plt.subplots(figsize=(2, 1.5))   # a small axes: everything shrinks
        >>> draw(rm, ax=small).texts[1].get_fontsize() < 8
        True
        >>> wide = RewardMachine(
        ...     state_transitions={0: {"A AND B": -1, "NOT A OR NOT B": 0}},
        ...     reward_transitions={0: {"A AND B": 1, "NOT A OR NOT B": 0}},
        ... )
        >>> ax = draw(wide, fontsize=12, max_width=4)   # a larger font, 4 inches at most
        >>> bool(ax.figure.get_size_inches()[0] <= 4), [t.get_text() for t in ax.texts][1:3]
        (True, ['A AND B\\n| r = 1', 'NOT A\\nOR NOT B\\n| r = 0'])
        >>> ax = draw(wide, max_width=1.5)   # too narrow for any label: tags and a key
        >>> [t.get_text() for t in ax.texts if t.get_gid() == "edge-key"]
        ['a', 'A AND B | r = 1', 'b', 'NOT A\\nOR NOT B\\n| r = 0']
        >>> plt.close("all")
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, FancyArrowPatch

    groups = _grouped(machine)
    raw = {}
    for u in machine.states:
        name = state_label(machine, u, tex=True)
        raw[u] = "$u_F$" if u == -1 and name == "u_F" else name
    name_size = _measure(set(raw.values()), fontsize + 2)
    names = {}
    for u, name in raw.items():
        names[u] = _wrap_name(name, _NAME_WIDTH,
                              lambda t: name_size.get(t) or _measure([t], fontsize + 2)[t])
    name_size = _measure(set(names.values()), fontsize + 2)
    n_cols = max(_depths(machine).values()) + 1 + bool(machine.terminal_states)

    def fit(layout, target):
        x0, x1, y0, y1 = layout["bounds"]
        return min(target[0] / (x1 - x0), target[1] / (y1 - y0))

    def width(layout):
        x0, x1, _, _ = layout["bounds"]
        return x1 - x0

    def choose(texts, most):
        size = _measure(set(texts.values()), fontsize)
        layouts = {}
        chosen = None
        for bands in range(1, most + 1):
            layout = layouts[bands] = _layout(machine, groups, texts, size, names, name_size,
                                              bands)
            if target is None:
                if width(layout) <= limit or bands == most:
                    chosen = layout
                    break
                continue
            if chosen is None or fit(layout, target) > fit(chosen, target) * 1.25:
                chosen = layout
        return layouts[1] if chosen is None else chosen

    def labelled(most):
        """The narrowest layout with the labels on the edges, broken at narrower widths
        in turn until it fits (on its own figure: a page's width).
        """
        best = None
        for line_width in line_widths if ax is None else (None,):
            wrap = (lambda s: s) if line_width is None else (
                lambda s, w=line_width: _wrap_label(s, fontsize, w))
            texts = {k: "\n".join(wrap(edge_label(e)) for e in es) for k, es in groups.items()}
            chosen = choose(texts, most)
            if best is None or width(chosen) < width(best):
                best = chosen
            if target is not None or width(best) <= limit:
                break
        return best

    target = None if ax is None else _axes_inches(ax)
    limit = MAX_WIDTH if max_width is None else max_width
    most = max(1, n_cols // 2) if n_cols >= 5 else 1  # only long machines wrap
    line_widths = (_LABEL_WIDTH,) + (() if max_width is None else _NARROWER_LABELS)
    best = labelled(most)
    keyed = edge_key or (edge_key is None and ax is None and max_width is not None
                         and width(best) > limit)
    key: list[tuple[float, float, str, str]] = []
    if keyed:
        tags = _edge_tags(machine, groups)
        # the key may be as wide as a max_width allows; else as wide as the diagram
        with_key = _with_key(machine, groups, tags, choose(tags, most), fontsize,
                             0.0 if max_width is None else max_width)
        snake = None
        if (edge_key is None and width(with_key[0]) > limit and n_cols == 4
                and max(Counter(_depths(machine).values()).values()) == 1):
            # a chain of four columns, one state in each, too wide even with a key (large
            # fonts, long state names): two columns to a row (its snake reads in order)
            snake = labelled(2)
        if snake is not None and width(snake) <= limit:
            best = snake
        else:
            best, key = with_key
    pos, final, shared = best["pos"], best["final"], best["shared"]
    radius = best["radius"]
    x0, x1, y0, y1 = best["bounds"]
    if ax is None:  # 1 data unit = 1 inch
        fig = plt.figure(figsize=(x1 - x0, y1 - y0))
        ax = fig.add_axes((0, 0, 1, 1))
        k = 1.0
    else:
        k = min(1.0, fit(best, target))  # everything measured in points shrinks with the axes
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.text(
        (x0 + x1) / 2,
        y1 - 0.05,
        title or type(machine).__name__,
        ha="center",
        va="top",
        fontsize=(fontsize + 2) * k,
    )

    label_box = dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.9)

    def edge_text(anchor, s, color):
        ax.text(*anchor, s, ha="center", va="center", fontsize=fontsize * k, color=color,
                bbox=label_box, zorder=7)

    for x, y, tag, text in key:
        ax.text(x, y, tag, ha="left", va="top", fontsize=fontsize * k, color="#274e13",
                fontweight="bold", zorder=6, gid="edge-key")
        ax.text(x + _KEY_TAG * fontsize / 8, y, text, ha="left", va="top",
                fontsize=fontsize * k, color="#274e13", zorder=6, gid="edge-key",
                multialignment="left")
    for kind, u, v, rad, anchor, s in final:
        if kind == "note":
            edge_text(anchor, s, "#990000")
            continue
        if kind == "loop":
            x, y = pos[u]
            up = best["side"][u]
            ax.add_patch(
                FancyArrowPatch(
                    (x - 0.12 * up, y + up * radius * 0.95),
                    (x + 0.12 * up, y + up * radius * 0.95),
                    connectionstyle="arc3,rad=-2.2",
                    arrowstyle="-|>",
                    mutation_scale=9 * k,
                    lw=1.0 * k,
                    color="#b45f06",
                )
            )
            edge_text(anchor, s, "#7f3f00")
            continue
        colour = "#cc4125" if v in shared else "#38761d"
        ax.add_patch(
            FancyArrowPatch(
                tuple(pos[u]),
                tuple(pos[v]),
                connectionstyle=f"arc3,rad={rad}",
                arrowstyle="-|>",
                mutation_scale=11 * k,
                lw=1.1 * k,
                color=colour,
                shrinkA=radius * 72 * k,
                shrinkB=radius * 72 * k,
            )
        )
        if s is not None:
            edge_text(anchor, s, "#274e13")
    for u, (x, y) in pos.items():
        terminal = machine.is_terminal(u)
        colour = "#d9ead3" if u == machine.u_0 else ("#f4cccc" if terminal else "#ffffff")
        ring = "#1155cc" if u == highlight else "black"
        ax.add_patch(
            Circle(
                (x, y),
                radius,
                facecolor=colour,
                edgecolor=ring,
                lw=(3.0 if u == highlight else 1.2) * k,
                zorder=8,
            )
        )
        if terminal:
            ax.add_patch(Circle((x, y), radius * 0.85, fill=False, edgecolor="black",
                                lw=1.0 * k, zorder=9))
        ax.text(x, y, names[u], ha="center", va="center", fontsize=(fontsize + 2) * k,
                zorder=10, multialignment="center")
    x, y = pos[machine.u_0]
    ax.add_patch(
        FancyArrowPatch((x - radius - 0.55, y), (x - radius, y), arrowstyle="-|>",
                        mutation_scale=11 * k, lw=1.2 * k)
    )
    return ax


__all__ = ["dot_quote", "draw", "edge_label", "state_label", "to_dot"]
