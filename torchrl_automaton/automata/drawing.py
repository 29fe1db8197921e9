"""PNG drawings of automata with matplotlib, so that no Graphviz binary is needed."""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from torchrl_automaton.automata.dfa import DFA


def _layers(dfa: "DFA") -> list[int]:
    rows = dfa.delta.tolist()
    depth = {0: 0}
    queue = deque([0])
    while queue:
        q = queue.popleft()
        for target in rows[q]:
            if target not in depth:
                depth[target] = depth[q] + 1
                queue.append(target)
    deepest = max(depth.values())
    return [depth.get(q, deepest + 1) for q in range(dfa.num_states)]


def draw_dfa(dfa: "DFA", path: Path, hide_self_loops: bool = True) -> None:
    """Columns by BFS depth, one circle per state, one arrow per (state, successor) pair
    labelled with all the symbols that take it; written atomically as PNG."""

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, FancyArrowPatch

    from torchrl_automaton._atomic import savefig_atomic

    depth = _layers(dfa)
    columns: dict[int, list[int]] = {}
    for q, d in enumerate(depth):
        columns.setdefault(d, []).append(q)
    xy = {}
    for d, states in columns.items():
        for i, q in enumerate(states):
            xy[q] = (3.0 * d, -2.0 * (i - (len(states) - 1) / 2))
    width = 3.0 * (max(columns) + 1) + 1
    height = 2.0 * max(len(s) for s in columns.values()) + 2
    fig, ax = plt.subplots(figsize=(max(4, 1.1 * width), max(3, 1.1 * height)))
    radius = 0.45
    for q, (x, y) in xy.items():
        color = "#f4a6a6" if dfa.dead[q] else ("#b8e0b8" if dfa.accepting[q] else "white")
        ax.add_patch(Circle((x, y), radius, facecolor=color, edgecolor="black", zorder=2))
        if dfa.accepting[q]:
            ax.add_patch(Circle((x, y), radius * 0.8, fill=False, edgecolor="black", zorder=3))
        ax.text(x, y, str(q), ha="center", va="center", zorder=4, fontsize=11)
    x0, y0 = xy[0]
    ax.annotate("", xy=(x0 - radius, y0), xytext=(x0 - 1.3, y0), arrowprops={"arrowstyle": "->"})
    for (q, target), symbols in dfa._edges().items():
        label = ",".join(dfa.alphabet[a] for a in symbols)
        (x1, y1), (x2, y2) = xy[q], xy[target]
        if q == target:
            if hide_self_loops:
                continue
            ax.add_patch(FancyArrowPatch((x1 - 0.2, y1 + radius), (x1 + 0.2, y1 + radius),
                                         connectionstyle="arc3,rad=-2.2", arrowstyle="->",
                                         mutation_scale=12, zorder=1))
            ax.text(x1, y1 + radius + 0.55, label, ha="center", fontsize=8)
            continue
        bend = 0.25 if (target, q) in dfa._edges() or abs(x2 - x1) < 1e-9 or x2 < x1 else 0.0
        # end on the circles' rims (in data units) so that the heads are not hidden under them
        length = max(((x2 - x1) ** 2 + (y2 - y1) ** 2) ** 0.5, 1e-9)
        ux, uy = (x2 - x1) / length, (y2 - y1) / length
        ax.add_patch(FancyArrowPatch((x1 + radius * ux, y1 + radius * uy), (x2 - radius * ux, y2 - radius * uy),
                                     connectionstyle=f"arc3,rad={bend}", arrowstyle="-|>", mutation_scale=14,
                                     shrinkA=0, shrinkB=0, color="black", zorder=3))
        mx, my = (x1 + x2) / 2, (y1 + y2) / 2 + (0.35 + bend * abs(x2 - x1) / 2 if bend else 0.2)
        ax.text(mx, my, label, ha="center", va="bottom", fontsize=8,
                bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 0.5})
    ax.set_xlim(-1.6, width - 0.5)
    ax.set_ylim(-height / 2, height / 2)
    ax.set_aspect("equal")
    ax.axis("off")
    savefig_atomic(fig, path, dpi=100)
    plt.close(fig)
