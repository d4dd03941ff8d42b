r"""``mood grid-counterfactual``: the counterfactual of every (cell, move) pair of the grid against its own step.

On the exhaustive grid data (every free cell ``c`` with every move once), each factual row ``(c, m)`` is
asked "had the move been ``m*``" for the three other moves: the flow world's counterfactual next state
(:meth:`~mood_cli.models.worlds.flow.FlowWorld.counterfactual_tuple` with ``do(a = a_{m*})``) is scored
against the env's own step ``next_cell(c, m*)`` with the metric of ``mood grid-errors``
(:func:`~mood_cli.stages.grid_errors.next_cell_error`). The error of a pair ``(c, m*)`` is the mean over
its three factual moves,

.. math:: e_{cf}(c, m^*) = \frac13 \sum_{m \ne m^*} |\widehat{\mathrm{cell}}'_{cf}(c, m \to m^*)
          - \mathrm{cell}'(c, m^*)|,

drawn beside the same world's interventional error ``e(c, m*)`` (its prediction from ``(c, a_{m*})``, as
``mood grid-errors`` scores it), with the seen (``c >= 45``) and unseen means of each.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mood_cli.core.artifacts import atomic_write, check_output_dir, write_csv
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import load_dataset
from mood_cli.envs.grid import GRID_ID, MOVE_ACTIONS, MOVES, SIZE, next_cell, observation
from mood_cli.models.worlds import load_world
from mood_cli.models.worlds.flow import FlowWorld
from mood_cli.stages.configs import GridCounterfactualConfig
from mood_cli.stages.grid_errors import (
    GRID_FIX,
    ModelErrors,
    cell_errors,
    grid_pairs,
    heatmaps,
    next_cell_error,
    seen_unseen_means,
)

__all__ = ["GridCounterfactualConfig", "GridCounterfactualResult", "counterfactual_cell_errors",
           "run_grid_counterfactual"]


@dataclass
class GridCounterfactualResult:
    models: list[ModelErrors]
    table_markdown: str
    table_path: Path
    csv_path: Path
    plot_path: Path


@torch.no_grad()
def counterfactual_cell_errors(world: FlowWorld, data) -> np.ndarray:
    """``errors[cell, move*]`` (225 x 4, NaN at obstacles): the mean counterfactual error over the factual moves."""
    cells, moves = grid_pairs(data)
    n, m = world.obs_dim, world.act_dim
    x = torch.as_tensor(data.tuples(), dtype=torch.float32)
    total = np.zeros((SIZE * SIZE, len(MOVES)))
    count = np.zeros((SIZE * SIZE, len(MOVES)))
    for alt in range(len(MOVES)):
        rows = np.flatnonzero(moves != alt)
        a_star = torch.as_tensor(MOVE_ACTIONS[alt]).expand(len(rows), m)
        x_cf, _ = world.counterfactual_tuple(x[rows], {n + j: a_star[:, j] for j in range(m)})
        truth = np.stack([observation(next_cell(int(c), alt)) for c in cells[rows]])
        err = next_cell_error(x_cf[:, n + m:2 * n + m].double().numpy(), truth)
        np.add.at(total, (cells[rows], alt), err)
        np.add.at(count, (cells[rows], alt), 1)
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def run_grid_counterfactual(cfg: GridCounterfactualConfig) -> GridCounterfactualResult:
    """Write ``grid_counterfactual.md``, ``.csv`` and ``.png`` (interventional and counterfactual heatmaps)."""
    out = check_output_dir(cfg.output)
    data = load_dataset(cfg.data)
    grid_pairs(data, cfg.data)
    world, _ = load_world(cfg.world, GRID_ID, source=cfg.data, fix=GRID_FIX)
    if not isinstance(world, FlowWorld):
        raise MoodError(f"world {cfg.world} is a {world.kind} world: only a flow world can answer counterfactual "
                        "queries; score the others with `mood grid-errors`")
    inter, _ = cell_errors(world, data)
    cf = counterfactual_cell_errors(world, data)
    models = []
    for suffix, err in (("interventional", inter), ("counterfactual", cf)):
        seen, unseen = seen_unseen_means(err)
        models.append(ModelErrors(f"{cfg.label} {suffix}", world.kind, err, err, seen, unseen,
                                  int(np.isinf(err).sum())))
    rows = [{"answer": mdl.label, "seen": mdl.seen, "unseen": mdl.unseen, "nonfinite": mdl.nonfinite}
            for mdl in models]
    md = io.StringIO()
    md.write("L1 error of the next cell against the grid's own step, mean over (state, move) pairs; the "
             "counterfactual of a pair is averaged over its three factual moves\n\n"
             "| answer | mean error seen (s >= 45) | mean error unseen (s < 45) | non-finite |\n|---|---|---|---|\n")
    for r in rows:
        md.write(f"| {r['answer']} | {r['seen']:.4g} | {r['unseen']:.4g} | {r['nonfinite']} |\n")
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"grid_counterfactual.{ext}" for ext in ("md", "csv", "png")]
    with atomic_write(paths[0]) as tmp:
        tmp.write_text(md.getvalue())
    write_csv(paths[1], rows)
    heatmaps(models, paths[2])
    return GridCounterfactualResult(models, md.getvalue(), *paths)
