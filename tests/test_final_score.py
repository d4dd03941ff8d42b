"""A policy run's final score (the mean of its last 3 evaluations, beside the last alone), and `mood report
--grid` over independent replicates: runs.csv's replicate column, means and standard errors over replicates,
old run folders read as before, and the archive and the grid scripts on the replicated layout."""

import csv
import importlib.util
import json
import math

import pytest

from mood_cli.core.stats import final_score, mean_se
from mood_cli.data.datasets import load_dataset
from mood_cli.stages.report import ReportConfig, replicate_of, run_grid_report, run_report
from mood_cli.stages.split import SplitConfig, run_split
from mood_cli.stages.train_policy import TrainPolicyConfig, run_train_policy

from .conftest import ROOT


def script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_final_score_is_the_mean_of_the_last_three_trained_evaluations():
    curve = [(0, 900.0), (100, 10.0), (200, 20.0), (300, 30.0), (400, 70.0)]
    assert final_score(curve) == pytest.approx(40.0)  # (20 + 30 + 70) / 3
    assert final_score(curve, last=1) == 70.0
    assert final_score(curve[:3]) == pytest.approx(15.0)  # fewer than 3: all of them, not the untrained one
    assert final_score([(0, 900.0), (20, 9.0)]) == 9.0
    assert final_score([(0, 5.0)]) == 5.0  # the untrained evaluation only where it is the only one
    with pytest.raises(ValueError, match="no final score"):
        final_score([])


def online(path, seed, setting="online-ppo"):
    """A real Online PPO run on InvertedPendulum: 8 episodes, an evaluation of 2 episodes every 2."""
    return run_train_policy(TrainPolicyConfig(str(path), env="InvertedPendulum-v5", algo="ppo", episodes=8,
                                              batch_episodes=2, eval_every=2, eval_episodes=2, seed=seed,
                                              setting=setting, quiet=True, device="cpu"))


def curve(folder):
    with open(folder / "metrics.csv", newline="") as f:
        return [(int(r["episodes"]), float(r["real_return"])) for r in csv.DictReader(f)]


def test_a_short_train_policy_run_records_the_final_score_and_the_last_evaluation(tmp_path):
    res = online(tmp_path / "run.pt", seed=0)
    points = curve(tmp_path / "run")
    assert [x for x, _ in points] == [0, 2, 4, 6, 8]
    returns = [y for _, y in points]
    saved = json.loads((tmp_path / "run" / "result.json").read_text())
    assert saved["final_return"] == pytest.approx(sum(returns[-3:]) / 3, rel=1e-6) == res.final_return
    assert saved["last_return"] == pytest.approx(returns[-1], rel=1e-6) == res.final_real_return
    assert math.isfinite(saved["best_real_return"])
    # `mood report` of the run: its final score, the last evaluation beside it in the CSV
    rep = run_report(ReportConfig(runs=[str(tmp_path / "run")], output=str(tmp_path / "rep"), random_episodes=0))
    assert rep.rows[0]["return"] == pytest.approx(res.final_return) and rep.rows[0]["last_return"] == pytest.approx(
        res.last_return)
    assert "mean over its last 3 evaluations" in rep.table_markdown


def test_grid_report_aggregates_over_replicates_and_reads_old_folders(ip_data, tmp_path, capsys):
    root = tmp_path / "exp"
    finals = {}
    for r, episodes in ((0, "0:60"), (1, "30:90"), (2, "60:120")):
        rep = root / "InvertedPendulum" / f"r{r}"
        rep.mkdir(parents=True)
        run_split(SplitConfig(str(ip_data), str(rep / "low.h5"), episodes=episodes))
        finals[r] = online(rep / "online-ppo" / f"seed{r}.pt", seed=r).final_return
    res = run_grid_report(str(root), str(tmp_path / "report"))
    cell = next(row for row in res.rows if row["setting"] == "ppo-low")
    m, se = mean_se(list(finals.values()))
    assert (cell["return"], cell["se"], cell["replicates"]) == (pytest.approx(m), pytest.approx(se), 3)
    assert f"{m:.0f} +- {se:.0f} (3)" in res.table_markdown and "over replicates" in res.table_markdown
    assert "each run's mean over its last 3 evaluations of 2 seeded real-env episodes." in res.table_markdown
    assert "its own data set, splits, models and policy seed" in res.table_markdown
    tops = [load_dataset(root / "InvertedPendulum" / f"r{r}" / "low.h5").top_return(0.1) for r in range(3)]
    assert f"| {sum(tops) / 3:.0f} [paper 150] |" in res.table_markdown  # the mean of the replicates' tops
    with open(res.runs_path, newline="") as f:
        per_run = list(csv.DictReader(f))
    assert [(row["replicate"], row["seed"]) for row in per_run] == [("0", "0"), ("1", "1"), ("2", "2")]
    assert [float(row["return"]) for row in per_run] == pytest.approx(list(finals.values()))
    assert all(row["last_return"] for row in per_run)
    with open(res.csv_path, newline="") as f:
        assert {"return", "se", "last_return", "last_se", "replicates"} <= set(next(csv.DictReader(f)))

    # the grid scripts read the replicated layout: the goals from results.csv (no complete cell here), the cost
    assert script("grid_goals").goals(str(res.csv_path)) == []
    cost = script("grid_cost").cost(str(root))
    assert list(cost) == ["InvertedPendulum"] and len(cost["InvertedPendulum"]["online-ppo"]) == 3
    # the archive keeps each replicate's split top and reports the same
    archive = script("archive_runs")
    assert archive.main([str(root), str(tmp_path / "kept")]) == 0
    assert (tmp_path / "kept" / "InvertedPendulum" / "r2" / "splits.json").is_file()
    kept = run_grid_report(str(tmp_path / "kept"), str(tmp_path / "report2"))
    assert kept.rows == res.rows and kept.table_markdown == res.table_markdown

    # a folder without replicate levels, whose summaries predate final_return: the last evaluation, over seeds
    old = tmp_path / "old" / "InvertedPendulum" / "online-ppo"
    lasts = []
    for seed in (0, 1):
        online(old / f"seed{seed}.pt", seed=seed)
        summary = old / f"seed{seed}" / "result.json"
        kept_keys = {k: v for k, v in json.loads(summary.read_text()).items() if k not in ("final_return",
                                                                                          "last_return")}
        summary.write_text(json.dumps(kept_keys))
        lasts.append(curve(old / f"seed{seed}")[-1][1])
    before = run_grid_report(str(tmp_path / "old"), str(tmp_path / "report3"))
    cell = next(row for row in before.rows if row["setting"] == "ppo-low")
    assert cell["return"] == pytest.approx(mean_se(lasts)[0]) and cell["replicates"] == 0 and cell["seeds"] == 2
    assert "over policy seeds" in before.table_markdown and "variance only" in before.table_markdown
    assert "each run's last evaluation of 2 seeded real-env episodes (these runs recorded only that" in \
        before.table_markdown


def test_the_replicate_is_the_first_rR_folder_below_the_root():
    from pathlib import Path

    assert replicate_of(Path("Hopper/r2/ppo-low/MOOD-CRL/seed2/config.yaml")) == 2
    assert replicate_of(Path("Hopper/ppo-low/MOOD-CRL/seed0/config.yaml")) is None
    assert replicate_of(Path("Hopper/r1x/online-ppo/seed0/config.yaml")) is None


def test_a_panel_with_fewer_runs_than_the_fullest_cell_says_so():
    """The grid figure's panel title names the methods whose spread covers fewer replicates."""
    from mood_cli.stages.report import _short_of

    def runs(n):
        return [{"replicate": r, "curve": [(0, 1.0)]} for r in range(n)]

    cells = {("E", "ppo-low", "Online"): runs(3), ("E", "ppo-low", "MOOD-CRL"): runs(2),
             ("E", "ppo-low", "MLP"): runs(2), ("E", "ppo-medium", "Online"): runs(3),
             ("E", "ppo-medium", "MOOD-CRL"): runs(3), ("E", "reinforce-low", "MOOD-CRL"): runs(1),
             ("E", "reinforce-low", "MLP"): runs(2), ("E", "reinforce-low", "Online"): runs(3)}
    assert _short_of(cells, "E", "ppo-low", 3) == "\n2 of 3 runs, Online 3"
    assert _short_of(cells, "E", "ppo-medium", 3) == ""
    assert _short_of(cells, "E", "reinforce-low", 3) == "\nMOOD-CRL 1, MLP 2 of 3 runs"
