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

from collections import defaultdict, deque
from typing import Any

import numpy as np

from crm.automaton.machine import Edge, Machine


def state_label(machine: Machine, u: int, tex: bool = False) -> str:
    """A state's name in drawings: ``machine.state_names[u]`` if given, else ``u_<id>``."""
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
    """``formula | counter update | reward`` of one edge, as drawn."""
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


def to_dot(machine: Machine) -> str:
    """Graphviz DOT source: terminal states are double circles, ``u_0`` has an entry arrow."""
    lines = [f"digraph {type(machine).__name__} {{", "  rankdir=LR;", '  node [shape=circle];',
             '  __start [shape=point, label=""];']
    for u in machine.states:
        shape = "doublecircle" if machine.is_terminal(u) else "circle"
        lines.append(f'  "{u}" [label="{state_label(machine, u)}", shape={shape}];')
    lines.append(f'  __start -> "{machine.u_0}";')
    for (u, v), edges in _grouped(machine).items():
        label = "\\n".join(edge_label(e).replace('"', '\\"') for e in edges)
        lines.append(f'  "{u}" -> "{v}" [label="{label}"];')
    lines.append("}")
    return "\n".join(lines)


def layout(machine: Machine, spacing: float = 2.6) -> dict[int, tuple[float, float]]:
    """State positions: columns by breadth-first distance from ``u_0``, terminals last."""
    depth = {machine.u_0: 0}
    queue = deque([machine.u_0])
    while queue:
        u = queue.popleft()
        for e in machine.edges.get(u, []):
            if e.target not in depth and not machine.is_terminal(e.target):
                depth[e.target] = depth[u] + 1
                queue.append(e.target)
    last = max(depth.values(), default=0)
    for u in machine.nonterminal_states:
        if u not in depth:  # unreachable from u_0: a column of its own
            last += 1
            depth[u] = last
    for u in machine.terminal_states:
        depth[u] = last + 1
    columns: dict[int, list[int]] = defaultdict(list)
    for u in machine.states:
        columns[depth[u]].append(u)
    pos = {}
    for col, members in columns.items():
        for row, u in enumerate(members):
            pos[u] = (spacing * col, -1.8 * (row - (len(members) - 1) / 2))
    return pos


def draw(machine: Machine, ax: Any = None, fontsize: float = 8.0, figsize=None) -> Any:
    """Draw the machine with matplotlib and return the ``Axes``.

    Every edge is labelled ``formula | counter update | reward``; parallel edges share one
    arrow with one line per formula.
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, FancyArrowPatch

    widest = max((len(edge_label(e)) for es in machine.edges.values() for e in es), default=0)
    pos = layout(machine, spacing=max(2.6, 0.075 * widest * fontsize / 8 + 0.8))
    if ax is None:
        xs = [p[0] for p in pos.values()]
        ys = [p[1] for p in pos.values()]
        size = figsize or (max(4.0, 0.75 * (max(xs) - min(xs)) + 3.5),
                           max(2.8, 1.2 * (max(ys) - min(ys)) + 2.6))
        _, ax = plt.subplots(figsize=size)
    radius = 0.42
    for u, (x, y) in pos.items():
        terminal = machine.is_terminal(u)
        colour = "#d9ead3" if u == machine.u_0 else ("#f4cccc" if terminal else "#ffffff")
        ax.add_patch(Circle((x, y), radius, facecolor=colour, edgecolor="black", lw=1.2, zorder=3))
        if terminal:
            ax.add_patch(Circle((x, y), radius * 0.8, fill=False, edgecolor="black", lw=1.0,
                                zorder=4))
        ax.text(x, y, state_label(machine, u, tex=True), ha="center", va="center",
                fontsize=fontsize + 3, zorder=5)
    x0, y0 = pos[machine.u_0]
    ax.add_patch(FancyArrowPatch((x0 - 1.2, y0), (x0 - radius, y0), arrowstyle="-|>",
                                 mutation_scale=12, lw=1.2))
    groups = _grouped(machine)
    for (u, v), edges in groups.items():
        text = "\n".join(edge_label(e) for e in edges)
        (x1, y1), (x2, y2) = pos[u], pos[v]
        if u == v:
            loop = FancyArrowPatch((x1 - 0.25, y1 + radius * 0.9), (x1 + 0.25, y1 + radius * 0.9),
                                   connectionstyle="arc3,rad=-1.8", arrowstyle="-|>",
                                   mutation_scale=10, lw=1.0, color="#b45f06")
            ax.add_patch(loop)
            ax.text(x1, y1 + radius + 0.55, text, ha="center", va="bottom", fontsize=fontsize,
                    color="#7f3f00")
            continue
        back = (v, u) in groups
        rad = 0.25 if back else 0.0
        d = np.array([x2 - x1, y2 - y1])
        unit = d / np.linalg.norm(d)
        start = np.array([x1, y1]) + unit * radius
        end = np.array([x2, y2]) - unit * radius
        ax.add_patch(FancyArrowPatch(tuple(start), tuple(end), connectionstyle=f"arc3,rad={rad}",
                                     arrowstyle="-|>", mutation_scale=12, lw=1.2,
                                     color="#38761d"))
        normal = np.array([unit[1], -unit[0]])
        mid = (start + end) / 2 + normal * rad * np.linalg.norm(end - start) * 0.5
        angle = float(np.degrees(np.arctan2(d[1], d[0])))
        if angle > 90 or angle < -90:
            angle -= 180 * np.sign(angle)
        ax.text(mid[0], mid[1], text, ha="center", va="bottom", fontsize=fontsize,
                color="#274e13", rotation=angle, rotation_mode="anchor")
    xs = [p[0] for p in pos.values()]
    ys = [p[1] for p in pos.values()]
    ax.set_xlim(min(xs) - 1.6, max(xs) + 1.6)
    ax.set_ylim(min(ys) - 1.0, max(ys) + 1.6)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(type(machine).__name__, fontsize=fontsize + 2)
    return ax


__all__ = ["draw", "edge_label", "layout", "state_label", "to_dot"]
