"""Draw a causal graph's adjacency as a labelled heat map, the s / a / s' / r blocks separated and named.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mood_cli.core.artifacts import atomic_write
from mood_cli.core.errors import MoodError
from mood_cli.graphs.format import CausalGraph

__all__ = ["draw_graph"]


_BLOCK_COLORS = {"s": "#1f77b4", "a": "#d62728", "s'": "#2ca02c", "r": "#9467bd"}


def draw_graph(graph: CausalGraph, output: str | Path, title: str | None = None) -> Path:
    """Draw the adjacency (rows: children, columns: parents) as a PNG, written atomically.

    The four blocks s, a, s', r are separated by lines and named on both axes; an edge is a
    cell coloured by its parent's block, the diagonal the flow adds is marked light grey, and
    the generation of each child is printed at the right.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    output = Path(output)
    if output.suffix.lower() != ".png":
        raise MoodError(f"output {output} must end in .png: `mood graph show` writes a PNG image")
    if output.is_dir():
        raise MoodError(f"output {output} is a folder: pass a file path with -o, e.g. graph.png")
    names = graph.variables
    D, n, m = len(names), len(graph.state), len(graph.action)
    bounds = [0, n, n + m, 2 * n + m, D]
    block_of = np.repeat(np.arange(4), np.diff(bounds))
    A = graph.adjacency().numpy()
    img = np.zeros((D, D))
    img[np.eye(D, dtype=bool)] = 1
    rows, cols = np.nonzero(A & ~np.eye(D, dtype=bool))
    img[rows, cols] = 2 + block_of[cols]
    cmap = ListedColormap(["white", "#e6e6e6", *_BLOCK_COLORS.values()])
    gen = {v: i + 1 for i, g in enumerate(graph.generations()) for v in g}
    size = max(6.5, 0.22 * D + 2.5)
    fig, ax = plt.subplots(figsize=(size + 1.2, size + 0.8))
    ax.imshow(img, cmap=cmap, vmin=-0.5, vmax=5.5, interpolation="nearest")
    fs = 9 if D <= 20 else 7
    ax.set_xticks(range(D), names, rotation=90, fontsize=fs)
    ax.set_yticks(range(D), names, fontsize=fs)
    ax.set_xticks(np.arange(-0.5, D, 1), minor=True)
    ax.set_yticks(np.arange(-0.5, D, 1), minor=True)
    ax.grid(which="minor", color="#f2f2f2", linewidth=0.5)
    ax.tick_params(which="minor", length=0)
    _label_blocks(ax, names, bounds, gen, fs)
    ax.set_xlim(-0.5, D + 1.5)
    ax.set_ylim(D - 0.5, -2.5)
    ax.spines[["top", "right"]].set_visible(False)
    ax.set_xlabel("parent (cause)", fontsize=fs + 1)
    ax.set_ylabel("child (effect)", fontsize=fs + 1)
    head = title or f"{Path(graph.source).name}" + (f" ({graph.env})" if graph.env else "")
    ax.set_title(f"{head}: {D} variables, {len(graph.edges)} edges, {len(graph.generations())} generations\n"
                 "row = child, column = parent; a cell's colour is its parent's block; grey: the diagonal "
                 "every flow layer keeps; gN: the child's generation", fontsize=fs + 1, wrap=True)
    fig.tight_layout()
    with atomic_write(output) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return output


def _label_blocks(ax: Any, names: list[str], bounds: list[int], gen: dict[str, int], fs: int) -> None:
    """Lines between the blocks s, a, s', r, their names on both axes, and each child's generation."""
    D = len(names)
    for b in bounds[1:-1]:
        ax.axhline(b - 0.5, color="black", linewidth=1.2)
        ax.axvline(b - 0.5, color="black", linewidth=1.2)
    labels = ["s (state)", "a (action)", "s' (next state)", "r (reward)"]
    for (lo, hi), lab, color in zip(zip(bounds[:-1], bounds[1:], strict=True), labels, _BLOCK_COLORS.values(),
                                    strict=True):
        mid, wide = (lo + hi - 1) / 2, hi - lo >= 0.08 * len(lab) * fs
        ax.text(mid, -1.0, lab if wide else lab.split(" ")[0], ha="center", va="bottom", fontsize=fs + 1,
                fontweight="bold", color=color)
        ax.text(D + 1.6, mid, lab, ha="left", va="center", fontsize=fs + 1, fontweight="bold", color=color,
                rotation=90 if wide else 0)
    for i, v in enumerate(names):
        ax.text(D - 0.3, i, f"g{gen[v]}", ha="left", va="center", fontsize=fs - 1, color="#555555")
