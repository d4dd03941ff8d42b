"""scripts/archive_runs.py: an experiment's logs without its data and checkpoints report the same."""

import importlib.util
import json
import shutil

import pytest

from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import load_dataset
from mood_cli.stages.evaluate import EvaluateConfig, run_evaluate
from mood_cli.stages.report import run_grid_report
from mood_cli.stages.split import SplitConfig, run_split
from mood_cli.stages.train_policy import TrainPolicyConfig, run_train_policy

from .conftest import ROOT

spec = importlib.util.spec_from_file_location("archive_runs", ROOT / "scripts" / "archive_runs.py")
archive_runs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(archive_runs)


def test_archive_keeps_logs_and_split_tops_and_reports_the_same(ip_data, tmp_path, capsys):
    src, dest = tmp_path / "exp", tmp_path / "kept"
    env = src / "InvertedPendulum"
    env.mkdir(parents=True)
    shutil.copyfile(ip_data, env / "data.h5")
    run_split(SplitConfig(str(env / "data.h5"), str(env / "low.h5"), episodes="0:80"))
    for seed in (0, 1):
        run_train_policy(TrainPolicyConfig(str(env / "online-ppo" / f"seed{seed}.pt"), env="InvertedPendulum-v5",
                                           algo="ppo", episodes=4, batch_episodes=2, eval_every=2, eval_episodes=2,
                                           seed=seed, setting="online-ppo", quiet=True))
    (env / "online-ppo" / "seed1" / "result.json").unlink()  # a run still going: not archived
    evaluation = env / "online-ppo" / "seed0.eval.json"  # the workflow's `evaluations` target writes these
    run_evaluate(EvaluateConfig(str(env / "online-ppo" / "seed0.pt"), episodes=2, json=str(evaluation)))
    before = run_grid_report(str(src), str(tmp_path / "r1"))

    assert archive_runs.main([str(src), str(dest)]) == 0
    assert "archived 1 finished stages and 1 evaluations" in capsys.readouterr().out
    kept = sorted(p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file())
    assert kept == ["InvertedPendulum/online-ppo/seed0.eval.json"] + [
        "InvertedPendulum/online-ppo/seed0/" + n for n in sorted(archive_runs.LOGS)] + [
        "InvertedPendulum/splits.json"]
    assert (dest / "InvertedPendulum/online-ppo/seed0.eval.json").read_bytes() == evaluation.read_bytes()
    top = json.loads((dest / "InvertedPendulum" / "splits.json").read_text())["low"]["top10_return"]
    assert top == load_dataset(env / "low.h5").top_return(0.1) > 0
    after = run_grid_report(str(dest), str(tmp_path / "r2"))
    # the same cells and returns, the same top-10% line; only the unfinished run is no longer listed
    assert after.rows == before.rows
    assert after.table_markdown == before.table_markdown.split("\nNot counted")[0]
    assert f"| {top:.0f} [paper 150] |" in after.table_markdown and after.plot_path.is_file()
    (dest / "InvertedPendulum" / "splits.json").write_text("[1, 2")  # a damaged archive: one clear error
    with pytest.raises(MoodError, match="splits.json is not valid JSON .*archive_runs.py"):
        run_grid_report(str(dest), str(tmp_path / "r3"))

    only = tmp_path / "only"  # --only: the stages matching a glob, the splits' tops all the same
    assert archive_runs.main([str(src), str(only), "--only", "*/online-*"]) == 0
    assert archive_runs.main([str(src), str(tmp_path / "none"), "--only", "*/iql-*"]) == 0
    assert "archived 1 finished stages and 1 evaluations" in capsys.readouterr().out
    assert (only / "InvertedPendulum/online-ppo/seed0/result.json").is_file()
    assert (only / "InvertedPendulum/online-ppo/seed0.eval.json").is_file()
    assert [p.name for p in (tmp_path / "none").rglob("*") if p.is_file()] == ["splits.json"]

    assert archive_runs.main([str(src), str(src / "inside")]) == 2
    assert "inside" in capsys.readouterr().err and not (src / "inside").exists()
    assert archive_runs.main([str(tmp_path / "missing"), str(dest)]) == 2


def test_archive_keeps_the_split_an_earlier_archive_wrote(ip_data, tmp_path, capsys):
    """Two roots, one with each split, archived into one folder: splits.json ends with both tops."""
    dest = tmp_path / "kept"
    tops = {}
    for q, episodes in (("low", "0:80"), ("medium", "80:120")):
        env = tmp_path / q / "InvertedPendulum"
        env.mkdir(parents=True)
        run_split(SplitConfig(str(ip_data), str(env / f"{q}.h5"), episodes=episodes))
        tops[q] = load_dataset(env / f"{q}.h5").top_return(0.1)
        assert archive_runs.main([str(tmp_path / q), str(dest)]) == 0
    kept = json.loads((dest / "InvertedPendulum" / "splits.json").read_text())
    assert kept == {q: {"top10_return": t} for q, t in tops.items()} and tops["low"] != tops["medium"]
    (dest / "InvertedPendulum" / "splits.json").write_text("{")  # damaged: refused, left as it was
    capsys.readouterr()
    assert archive_runs.main([str(tmp_path / "low"), str(dest)]) == 2
    assert "splits.json is not valid JSON" in capsys.readouterr().err
    assert (dest / "InvertedPendulum" / "splits.json").read_text() == "{"


def test_overlay_grid_puts_the_overlay_runs_in_place_of_the_base_ones(tmp_path):
    """scripts/overlay_grid.sh: a rerun cell's policy runs replace the archived ones in the grid report."""
    import csv
    import os
    import subprocess
    import sys

    base, over = tmp_path / "base", tmp_path / "over"
    shutil.copytree(ROOT / "results" / "fast" / "InvertedPendulum", base / "InvertedPendulum")
    run = "InvertedPendulum/r1/ppo-low/MOOD-CRL/seed1"
    shutil.copytree(base / run, over / run)
    res = json.loads((over / run / "result.json").read_text())
    res["final_return"] = res["last_return"] = 12.5
    (over / run / "result.json").write_text(json.dumps(res))
    added = tmp_path / "over2/InvertedPendulum/r1/iql-low/seed1"  # a second overlay: a method the base lacks
    shutil.copytree(base / "InvertedPendulum/r1/optidice-low/seed1", added)
    cfg = (added / "config.yaml").read_text()
    (added / "config.yaml").write_text(cfg.replace("algo: optidice", "algo: iql")
                                       .replace("setting: optidice-low", "setting: iql-low")
                                       .replace("method: OptiDICE", "method: IQL"))
    res["final_return"] = res["last_return"] = 7.5
    (added / "result.json").write_text(json.dumps(res))
    mood = f"{sys.executable} -m mood_cli --threads 1"
    script = str(ROOT / "scripts" / "overlay_grid.sh")
    out = subprocess.run(["bash", script, str(base), str(over), str(tmp_path / "over2"), str(tmp_path / "rep")],
                         capture_output=True,
                         text=True, env={**os.environ, "MOOD": mood})
    assert out.returncode == 0, out.stderr
    assert out.stdout.count("1 policy runs of") == 2
    with open(tmp_path / "rep" / "runs.csv") as f:
        rows = {(r["setting"], r["method"], r["replicate"]): float(r["return"]) for r in csv.DictReader(f)}
    assert rows[("ppo-low", "MOOD-CRL", "1")] == 12.5
    assert rows[("ppo-low", "MOOD-CRL", "0")] != 12.5 and rows[("ppo-low", "MLP", "1")] != 12.5
    assert rows[("iql-low", "IQL", "1")] == 7.5 and rows[("optidice-low", "OptiDICE", "1")] != 7.5
    with open(tmp_path / "rep" / "results.csv") as f:
        cells = {(r["setting"], r["method"]): r for r in csv.DictReader(f)}
    for low in ("reinforce-low", "ppo-low"):  # a data-only agent serves every column of its data quality
        assert cells[(low, "IQL")]["replicates"] == "1" and float(cells[(low, "IQL")]["return"]) == 7.5
    assert ("ppo-medium", "IQL") not in cells
    bad = subprocess.run(["bash", script, str(base), str(tmp_path / "none"), str(tmp_path / "rep2")],
                         capture_output=True, text=True, env={**os.environ, "MOOD": mood})
    assert bad.returncode == 2 and "is not a folder" in bad.stderr and not (tmp_path / "rep2").exists()
