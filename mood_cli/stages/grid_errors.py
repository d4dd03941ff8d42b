r"""The paper's grid experiment: L1 next-state error of world models per grid state and action.

For every (free cell ``s``, move ``m``) pair of ``mood/Grid15x15-v0`` (the exhaustive data set of
``mood collect --env mood/Grid15x15-v0 --exhaustive``), each world predicts the next observation
``(row', col', cell')`` from ``(s, a_m)`` with its point prediction (``WorldModel.predict_mean``). The
error of a pair is the L1 error of the predicted next state number (the paper's "state"):

.. math:: e(s, m) = |\widehat{\mathrm{cell}}'(s, a_m) - \mathrm{cell}'(s, m)|

where ``cell'`` is the observation's third component. The predicted third component is used as it is,
not re-derived as ``15 row' + col'``: it is the model's own prediction of the paper's state number (the
causal graph makes it a child of next_row and next_col; the MLP predicts it as one more output), so
each model is scored on what it says the next state is. The re-derived number would weight a row error
15 times a column error and score a quantity no model outputs; it is kept as a diagnostic column
(``error_rowcol``) of the per-pair CSV. Seen states are ``s >= 45`` (the training split
``--states 45:225``), unseen ``s < 45`` (the top three rows); each mean is over that set's
(state, action) pairs. Obstacle cells have no pairs (NaN in the arrays).

``unseen_revealable`` is the mean over the unseen pairs whose answer the training data can reveal
(:func:`revealable_pairs`): the true move succeeds (the next cell differs from the cell) and the target
cell is shown to be free by the seen split, i.e. it is a state or a next state of some seen pair. A
move from rows 0-2 into row 2 or 3 can be revealable (up-moves from row 3 show which row-2 cells are
free); a move into rows 0-1 never is, because no seen transition reaches them, so no model can know
whether that cell is an obstacle.

Example:
    >>> truth = np.array([[0.0, 1.0, 1.0]], np.float32)
    >>> next_cell_error(truth, truth).tolist(), next_cell_error(truth + 0.5, truth).tolist()
    ([0.0], [0.5])
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from mood_cli.core.artifacts import atomic_write, check_output_dir, write_csv
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import TransitionData, load_dataset
from mood_cli.envs.grid import GRID_ID, MOVES, OBSTACLES, SIZE, free_cells, move_of, state_index
from mood_cli.models.worlds import load_world
from mood_cli.models.worlds.base import WorldModel
from mood_cli.stages.configs import GridErrorsConfig, parse_world_spec

__all__ = [
    "UNSEEN_BELOW", "GridErrorsConfig", "GridErrorsResult", "ModelErrors", "parse_world_spec",
    "next_cell_error", "grid_pairs", "cell_errors", "seen_unseen_means", "grid_errors", "heatmaps", "run_grid_errors",
    "revealable_pairs", "GRID_FIX",
]

UNSEEN_BELOW = 45  # the paper's test states: s < 45 (rows 0-2); the training states are s >= 45


@dataclass
class ModelErrors:
    """One world's errors: ``errors[cell, move]`` (225 x 4, NaN at obstacles) and its means."""

    label: str
    kind: str
    errors: np.ndarray
    errors_rowcol: np.ndarray
    seen: float
    unseen: float
    nonfinite: int
    unseen_revealable: float = float("nan")


@dataclass
class GridErrorsResult:
    models: list[ModelErrors]
    baseline: str
    table_markdown: str
    table_path: Path
    csv_path: Path
    pairs_csv_path: Path
    plot_path: Path
    rows: list[dict] = field(default_factory=list)


def next_cell_error(predicted: np.ndarray, true: np.ndarray) -> np.ndarray:
    """``|cell' predicted - cell' true|`` per row of two (N, 3) next-observation arrays; inf where
    the prediction is not finite (a non-finite prediction is the worst error, never a silent zero)."""
    pred, true = np.asarray(predicted, np.float64), np.asarray(true, np.float64)
    err = np.abs(pred[:, 2] - true[:, 2])
    return np.where(np.isfinite(pred).all(1), err, np.inf)


def _rowcol_error(predicted: np.ndarray, true: np.ndarray) -> np.ndarray:
    """The diagnostic ``|15 row' + col' (predicted) - cell' true|``."""
    pred = np.asarray(predicted, np.float64)
    err = np.abs(SIZE * pred[:, 0] + pred[:, 1] - np.asarray(true, np.float64)[:, 2])
    return np.where(np.isfinite(pred).all(1), err, np.inf)


def grid_pairs(data: TransitionData, source: str = "the data set") -> tuple[np.ndarray, np.ndarray]:
    """The (cell, move) of every row of an exhaustive grid data set, checked to hold each
    (free cell, move) pair exactly once."""
    if data.env_id != GRID_ID or (data.obs_dim, data.act_dim) != (3, 2):
        raise MoodError(f"{source} was collected on {data.env_id or 'an unnamed env'}, not {GRID_ID}: pass "
                        f"the file of `mood collect --env {GRID_ID} --exhaustive`")
    cells = state_index(data.observations)
    moves = np.array([move_of(a) for a in data.actions], dtype=np.int64)
    want = {(c, m) for c in free_cells() for m in range(len(MOVES))}
    have = list(zip(cells.tolist(), moves.tolist(), strict=True))
    if len(have) != len(want) or set(have) != want:
        raise MoodError(f"{source} has {len(have)} transitions covering {len(set(have) & want)} of the grid's "
                        f"{len(want)} (free cell, move) pairs: pass the file of "
                        f"`mood collect --env {GRID_ID} --exhaustive`, not a split or a policy's data")
    return cells, moves


@torch.no_grad()
def _predict(world: WorldModel, data: TransitionData) -> np.ndarray:
    world.eval()
    s = torch.as_tensor(data.observations, dtype=torch.float32)
    a = torch.as_tensor(data.actions, dtype=torch.float32)
    return world.predict_mean(s, a)[0].double().numpy()


def cell_errors(world: WorldModel, data: TransitionData) -> tuple[np.ndarray, np.ndarray]:
    """A world's ``(errors, errors_rowcol)``, each (225, 4) indexed ``[cell, move]``, NaN at obstacles.

    ``errors`` is :func:`next_cell_error` (the metric); ``errors_rowcol`` the re-derived diagnostic.
    """
    cells, moves = grid_pairs(data)
    if world.facts.get("env_id") != GRID_ID:
        raise MoodError(f"the world was fitted on {world.facts.get('env_id')} data, not {GRID_ID}: fit it on "
                        f"the grid's seen split (`mood split all.h5 --states 45:225`)")
    pred = _predict(world, data)
    out = np.full((2, SIZE * SIZE, len(MOVES)), np.nan)
    out[0, cells, moves] = next_cell_error(pred, data.next_observations)
    out[1, cells, moves] = _rowcol_error(pred, data.next_observations)
    return out[0], out[1]


def seen_unseen_means(errors: np.ndarray, unseen_below: int = UNSEEN_BELOW) -> tuple[float, float]:
    """Mean of ``errors[cell, move]`` over the pairs with ``cell >= unseen_below`` (seen) and
    ``cell < unseen_below`` (unseen), ignoring obstacle cells (NaN)."""
    return float(np.nanmean(errors[unseen_below:])), float(np.nanmean(errors[:unseen_below]))


def revealable_pairs(data: TransitionData, unseen_below: int = UNSEEN_BELOW) -> np.ndarray:
    """(225, 4) bool ``[cell, move]``: unseen pairs whose move succeeds into a cell the seen split shows free."""
    cells, moves = grid_pairs(data)
    nxt = state_index(data.next_observations)
    seen = cells >= unseen_below
    shown_free = set(cells[seen].tolist()) | set(nxt[seen].tolist())
    out = np.zeros((SIZE * SIZE, len(MOVES)), dtype=bool)
    ok = ~seen & (nxt != cells) & np.isin(nxt, sorted(shown_free))
    out[cells[ok], moves[ok]] = True
    return out


def grid_errors(worlds: Sequence[tuple[str, WorldModel]], data: TransitionData) -> list[ModelErrors]:
    """Every world's per-pair errors and seen / unseen / unseen-revealable means on an exhaustive grid data set."""
    reveal = revealable_pairs(data)
    models = []
    for label, world in worlds:
        err, err_rc = cell_errors(world, data)
        seen, unseen = seen_unseen_means(err)
        rev = float(err[reveal].mean()) if reveal.any() else float("nan")
        models.append(ModelErrors(label, world.kind, err, err_rc, seen, unseen, int(np.isinf(err).sum()), rev))
    return models


GRID_FIX = "fit it on the grid's seen split (`mood split all.h5 --states 45:225 -o seen.h5`)"


def _load_world(label: str, path: str, data: str = "the grid data") -> WorldModel:
    return load_world(path, GRID_ID, source=data, fix=GRID_FIX, what=f"world {label}")[0]


def run_grid_errors(cfg: GridErrorsConfig) -> GridErrorsResult:
    """Score every world on every (state, action) pair; write ``grid_errors.md``, ``grid_errors.csv``
    (one row per model), ``grid_errors_pairs.csv`` (one row per model and pair) and ``grid_errors.png``."""
    if not cfg.worlds:
        raise MoodError("give at least one --world LABEL=PATH (e.g. --world CNF=world.pt --world MLP=mlp.pt)")
    labels = [label for label, _ in cfg.worlds]
    if len(set(labels)) != len(labels):
        raise MoodError(f"world labels {', '.join(labels)} repeat: give each --world a distinct LABEL=PATH")
    baseline = cfg.baseline or labels[-1]
    if baseline not in labels:
        raise MoodError(f"--baseline {baseline} is not a world label ({', '.join(labels)}): pass one of them")
    out = check_output_dir(cfg.output)
    data = load_dataset(cfg.data)
    cells, moves = grid_pairs(data, cfg.data)
    models = grid_errors([(label, _load_world(label, path, cfg.data)) for label, path in cfg.worlds], data)
    base = next(m for m in models if m.label == baseline)
    reveal = revealable_pairs(data)
    rows = [{"model": m.label, "kind": m.kind, "seen": m.seen, "unseen": m.unseen,
             "unseen_revealable": m.unseen_revealable,
             "unseen_ratio": m.unseen / base.unseen if base.unseen > 0 else float("nan"),
             "unseen_revealable_ratio": m.unseen_revealable / base.unseen_revealable
             if base.unseen_revealable > 0 else float("nan"),
             "seen_ratio": m.seen / base.seen if base.seen > 0 else float("nan"),
             "nonfinite": m.nonfinite} for m in models]
    md = io.StringIO()
    md.write(f"L1 error of the predicted next cell, mean over (state, action) pairs; ratio = unseen error / "
             f"{baseline}'s unseen error\n\n")
    md.write(f"| model | kind | mean error seen (s >= 45) | mean error unseen (s < 45) | ratio | unseen revealable "
             f"({int(reveal.sum())} pairs) | ratio |\n|---|---|---|---|---|---|---|\n")
    for r in rows:
        md.write(f"| {r['model']} | {r['kind']} | {r['seen']:.4g} | {r['unseen']:.4g} | {r['unseen_ratio']:.3g} | "
                 f"{r['unseen_revealable']:.4g} | {r['unseen_revealable_ratio']:.3g} |\n")
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / name for name in ("grid_errors.md", "grid_errors.csv", "grid_errors_pairs.csv",
                                     "grid_errors.png")]
    with atomic_write(paths[0]) as tmp:
        tmp.write_text(md.getvalue())
    write_csv(paths[1], rows)
    truth = state_index(data.next_observations)
    with atomic_write(paths[2]) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["model", "cell", "row", "col", "move", "seen", "revealable", "true_next_cell", "error",
                    "error_rowcol"])
        for m in models:
            for c, mv, t in zip(cells.tolist(), moves.tolist(), truth.tolist(), strict=True):
                w.writerow([m.label, c, c // SIZE, c % SIZE, MOVES[mv], int(c >= UNSEEN_BELOW), int(reveal[c, mv]), t,
                            f"{m.errors[c, mv]:.6g}", f"{m.errors_rowcol[c, mv]:.6g}"])
    heatmaps(models, paths[3])
    return GridErrorsResult(models, baseline, md.getvalue(), paths[0], paths[1], paths[2], paths[3], rows)


def heatmaps(models: list[ModelErrors], path: Path) -> None:
    """One row of 4 heatmaps (left, down, right, up) per model on a shared log colour scale."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Rectangle

    stack = np.stack([m.errors for m in models])
    finite = stack[np.isfinite(stack)]
    floor = 1e-3  # smaller errors (and exact zeros) are drawn at the floor's colour
    vmax = max(float(finite.max()) if finite.size else 1.0, floor * 10)
    norm = LogNorm(vmin=floor, vmax=vmax)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad="white", over="red")
    fig, axes = plt.subplots(len(models), len(MOVES), figsize=(3.1 * len(MOVES) + 1.3, 3.2 * len(models)),
                             dpi=110, squeeze=False)
    image = None
    for i, m in enumerate(models):
        for j, move in enumerate(MOVES):
            ax = axes[i][j]
            grid = np.clip(m.errors[:, j], floor, None).reshape(SIZE, SIZE)  # NaN (obstacles) stay NaN
            grid = np.where(np.isinf(grid), vmax * 10, grid)
            image = ax.imshow(grid, cmap=cmap, norm=norm, interpolation="nearest")
            for cell in OBSTACLES:
                r, c = divmod(cell, SIZE)
                ax.add_patch(Rectangle((c - 0.5, r - 0.5), 1, 1, facecolor="0.35", edgecolor="none"))
            ax.axhline(UNSEEN_BELOW // SIZE - 0.5, color="red", lw=1.6, ls="--")
            ax.set_xticks(range(0, SIZE, 2))
            ax.set_yticks(range(0, SIZE, 2))
            ax.tick_params(labelsize=7)
            ax.set_title(f"{m.label}: {move}", fontsize=10)
            if j == 0:
                ax.set_ylabel(f"{m.label} ({m.kind})\nseen {m.seen:.3g}, unseen {m.unseen:.3g}\nrow", fontsize=9)
            if i == len(models) - 1:
                ax.set_xlabel("col", fontsize=9)
    fig.tight_layout(rect=(0, 0.04, 0.9, 1))
    cax = fig.add_axes((0.915, 0.12, 0.018, 0.76))
    bar = fig.colorbar(image, cax=cax, extend="both")
    bar.set_label("|predicted cell' - true cell'| (log scale)", fontsize=9)
    fig.text(0.01, 0.01, f"grey: obstacle; red dashed line: unseen states s < {UNSEEN_BELOW} above, seen below; "
             f"errors below {floor:g} drawn at {floor:g}", fontsize=8)
    with atomic_write(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
