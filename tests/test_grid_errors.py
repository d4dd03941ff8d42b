"""The grid experiment's error table: shapes, the seen/unseen split, zero error for the true dynamics,
the CLI's output files and a bad input (a tiny budget: a few epochs, small networks)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from mood_cli.cli.app import app
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import load_dataset
from mood_cli.envs.grid import GRID_ID, OBSTACLES, SIZE, move_of, next_cell, observation
from mood_cli.envs.real import env_facts
from mood_cli.models.worlds.base import WorldModel
from mood_cli.stages.grid_errors import cell_errors, grid_errors, next_cell_error, seen_unseen_means

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory) -> Path:
    """The exhaustive data, its seen split, a 2-epoch causal-flow world and a 2-epoch MLP world."""
    from mood_cli.stages.collect import CollectConfig, run_collect
    from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow
    from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper
    from mood_cli.stages.split import SplitConfig, run_split

    d = tmp_path_factory.mktemp("grid")
    run_collect(CollectConfig(GRID_ID, 1, str(d / "all.h5"), exhaustive=True, quiet=True))
    run_split(SplitConfig(str(d / "all.h5"), str(d / "seen.h5"), states="45:225"))
    run_fit_flow(FitFlowConfig(str(d / "seen.h5"), str(d / "flow.pt"), str(ROOT / "graphs" / "grid.yaml"),
                               epochs=2, transforms=2, hidden=(16, 16), quiet=True))
    run_fit_mapper(FitMapperConfig(str(d / "seen.h5"), str(d / "cnf.pt"), flow=str(d / "flow.pt"), epochs=2,
                                   hidden=(32, 32), quiet=True))
    run_fit_mapper(FitMapperConfig(str(d / "seen.h5"), str(d / "mlp.pt"), kind="mlp", epochs=2, hidden=(32, 32),
                                   quiet=True))
    return d


class TrueWorld(WorldModel):
    """The env's own dynamics (plus an optional constant offset on every coordinate) as a world."""

    kind = "true"

    def __init__(self, env_id: str = GRID_ID, offset: float = 0.0) -> None:
        super().__init__({**env_facts(GRID_ID), "env_id": env_id})
        self.offset = offset

    def predict(self, s: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        pairs = zip(s[:, 2].tolist(), a.tolist(), strict=True)
        nxt = [observation(next_cell(int(round(c)), move_of(act))) for c, act in pairs]
        s2 = torch.as_tensor(np.stack(nxt)) + self.offset
        return s2, torch.zeros(len(s)), torch.zeros(len(s))


def test_true_dynamics_have_zero_error_and_an_offset_its_size(grid_run):
    data = load_dataset(grid_run / "all.h5")
    assert next_cell_error(data.next_observations, data.next_observations).max() == 0.0
    err, err_rc = cell_errors(TrueWorld(), data)
    assert np.nanmax(err) == 0.0 and np.nanmax(err_rc) == 0.0
    assert seen_unseen_means(err) == (0.0, 0.0)
    off, off_rc = cell_errors(TrueWorld(offset=0.25), data)
    assert np.allclose(off[~np.isnan(off)], 0.25)
    assert np.allclose(off_rc[~np.isnan(off_rc)], 0.25 * (SIZE + 1))  # 15 row + col: 16 offsets of 0.25


def test_shapes_obstacles_and_the_seen_unseen_split(grid_run):
    data = load_dataset(grid_run / "all.h5")
    from mood_cli.stages.grid_errors import _load_world

    models = grid_errors([("CNF", _load_world("CNF", str(grid_run / "cnf.pt"))),
                          ("MLP", _load_world("MLP", str(grid_run / "mlp.pt")))], data)
    assert [(m.label, m.kind) for m in models] == [("CNF", "flow"), ("MLP", "mlp")]
    obstacle = np.array([c in OBSTACLES for c in range(SIZE * SIZE)])
    for m in models:
        assert m.errors.shape == m.errors_rowcol.shape == (SIZE * SIZE, 4)
        assert np.isnan(m.errors[obstacle]).all() and np.isfinite(m.errors[~obstacle]).all()
        per_pair = m.errors[~obstacle]
        cells = np.flatnonzero(~obstacle)
        seen_pairs, unseen_pairs = per_pair[cells >= 45], per_pair[cells < 45]
        assert (len(seen_pairs) * 4, len(unseen_pairs) * 4) == (556, 164)
        assert m.seen == pytest.approx(seen_pairs.mean()) and m.unseen == pytest.approx(unseen_pairs.mean())
    # a world whose error is 1 on unseen states only: the split puts the cell-44 / cell-45 boundary right
    err = np.where(np.arange(SIZE * SIZE)[:, None] < 45, 1.0, 0.0) * np.ones((1, 4))
    err[list(OBSTACLES)] = np.nan
    assert seen_unseen_means(err) == (0.0, 1.0)


def test_cli_writes_table_csv_and_png(grid_run, tmp_path):
    out = tmp_path / "report"
    res = CliRunner().invoke(app, ["grid-errors", "--world", f"CNF={grid_run / 'cnf.pt'}", "--world",
                                   f"MLP={grid_run / 'mlp.pt'}", "--data", str(grid_run / "all.h5"), "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert "| CNF | flow |" in res.output and "| MLP | mlp |" in res.output
    with open(out / "grid_errors.csv") as f:
        rows = list(csv.DictReader(f))
    assert [r["model"] for r in rows] == ["CNF", "MLP"] and float(rows[1]["unseen_ratio"]) == 1.0
    assert float(rows[0]["unseen_ratio"]) == pytest.approx(float(rows[0]["unseen"]) / float(rows[1]["unseen"]))
    with open(out / "grid_errors_pairs.csv") as f:
        assert sum(1 for _ in f) == 1 + 2 * 720
    assert (out / "grid_errors.md").read_text().count("\n| ") == 3
    assert (out / "grid_errors.png").read_bytes()[:4] == b"\x89PNG"


def test_bad_input_is_one_line_and_exit_2(grid_run, tmp_path):
    with pytest.raises(MoodError, match="fitted on InvertedPendulum-v5"):
        cell_errors(TrueWorld("InvertedPendulum-v5"), load_dataset(grid_run / "all.h5"))
    proc = subprocess.run([sys.executable, "-m", "mood_cli", "grid-errors", "--world", f"CNF={grid_run / 'cnf.pt'}",
                           "--data", str(grid_run / "seen.h5"), "-o", str(tmp_path / "r")],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr + proc.stdout
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and "--exhaustive" in lines[0], proc.stderr
    assert "556 transitions" in lines[0] and not (tmp_path / "r").exists()
