"""kill -9, then --resume: the result equals an uninterrupted run's. Same seed: same data, same metrics."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import torch

from mood_cli.stages.collect import CollectConfig, run_collect

from .conftest import IP_GRAPH


def mood_cmd(*args):
    return [sys.executable, "-m", "mood_cli", "--threads", "1", *map(str, args)]


def metrics(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]


def wall_s(path):
    with open(path, newline="") as f:
        return [float(row["wall_s"]) for row in csv.DictReader(f)]


def kill_after_checkpoint(args, run_dir, timeout=240, cwd=None):
    """Start a stage, kill -9 it as soon as its first resume.pt exists; return True if it was killed."""
    proc = subprocess.Popen(mood_cmd(*args), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=cwd)
    t0 = time.time()
    while time.time() - t0 < timeout:
        if (run_dir / "resume.pt").exists():
            time.sleep(0.3)  # let it get a little further than the checkpoint
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            return True
        if proc.poll() is not None:
            return False
        time.sleep(0.01)
    proc.kill()
    raise AssertionError("no resume checkpoint appeared")


def state(path, key):
    return torch.load(path, weights_only=True)[key]


def test_fit_flow_resumes_to_the_same_result(ip_data, tmp_path):
    base = ["fit-flow", ip_data, "--graph", IP_GRAPH, "--epochs", 150, "--hidden", "16,16", "--checkpoint-every",
            10, "-q"]
    subprocess.run(mood_cmd(*base, "-o", tmp_path / "full.pt"), check=True, capture_output=True)
    out = tmp_path / "cut.pt"
    assert kill_after_checkpoint([*base, "-o", out], tmp_path / "cut"), "finished before it could be killed"
    assert not out.exists()
    subprocess.run(mood_cmd(*base, "-o", out, "--resume"), check=True, capture_output=True)
    a, b = state(tmp_path / "full.pt", "flow_state"), state(out, "flow_state")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert metrics(tmp_path / "full" / "metrics.csv") == metrics(tmp_path / "cut" / "metrics.csv")
    assert wall_s(tmp_path / "cut" / "metrics.csv") == sorted(wall_s(tmp_path / "cut" / "metrics.csv"))
    assert not (tmp_path / "cut" / "resume.pt").exists()


def test_fit_mapper_mopo_resumes_to_the_same_result(ip_data, tmp_path):
    """MOPO's early-stopping fit continues with its best weights, scores and patience count."""
    base = ["fit-mapper", ip_data, "--kind", "mopo", "--epochs", 300, "--lr", 0.01, "--batch-size", 32,
            "--checkpoint-every", 25, "-q"]  # it stops after about 35 epochs: cut where members stall
    subprocess.run(mood_cmd(*base, "-o", tmp_path / "full.pt"), check=True, capture_output=True)
    out = tmp_path / "cut.pt"
    assert kill_after_checkpoint([*base, "-o", out], tmp_path / "cut"), "finished before it could be killed"
    subprocess.run(mood_cmd(*base, "-o", out, "--resume"), check=True, capture_output=True)
    a, b = state(tmp_path / "full.pt", "mopo_state"), state(out, "mopo_state")
    assert all(torch.equal(a[k], b[k]) for k in a)
    rows = metrics(tmp_path / "full" / "metrics.csv")
    assert 10 < len(rows) < 300 and rows == metrics(tmp_path / "cut" / "metrics.csv")  # it stopped early
    assert "resumed after epoch" in (tmp_path / "cut" / "log.txt").read_text()


def test_train_policy_resumes_to_the_same_result(ip_world, tmp_path):
    base = ["train-policy", "--world", ip_world, "--algo", "ppo", "--episodes", 120, "--batch-episodes", 4,
            "--eval-every", 4, "--eval-episodes", 2, "--max-steps", 30, "-q"]
    subprocess.run(mood_cmd(*base, "-o", tmp_path / "full.pt"), check=True, capture_output=True)
    out = tmp_path / "cut.pt"
    assert kill_after_checkpoint([*base, "-o", out], tmp_path / "cut")
    subprocess.run(mood_cmd(*base, "-o", out, "--resume"), check=True, capture_output=True)
    a, b = state(tmp_path / "full.pt", "policy_state"), state(out, "policy_state")
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert metrics(tmp_path / "full" / "metrics.csv") == metrics(tmp_path / "cut" / "metrics.csv")
    assert wall_s(tmp_path / "cut" / "metrics.csv") == sorted(wall_s(tmp_path / "cut" / "metrics.csv"))


def test_resumed_clock_continues(tmp_path):
    """wall_s in metrics.csv and result.json adds up the segments instead of restarting at 0."""
    from mood_cli.core.runs import RunDir

    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "metrics.csv").write_text("wall_s,epoch\n400.5,1\n1000.0,2\n1500.0,3\n")
    run = RunDir(tmp_path / "r", {"epochs": 5}, resume_rows=2)  # the checkpoint had written rows 1 and 2
    run.log("resumed after epoch 2")
    run.metric({"epoch": 3})
    run.finish({"done": True})
    assert float((tmp_path / "r" / "log.txt").read_text().split("s]")[0].strip("[ ")) >= 1000.0
    assert wall_s(tmp_path / "r" / "metrics.csv")[:2] == [400.5, 1000.0]
    assert 1000.0 <= wall_s(tmp_path / "r" / "metrics.csv")[2] < 1100.0
    assert 1000.0 <= json.loads((tmp_path / "r" / "result.json").read_text())["wall_s"] < 1100.0


def test_resume_with_other_options_is_refused(ip_data, tmp_path):
    run = tmp_path / "f"
    run.mkdir()
    from mood_cli.core.resume import save_resume
    from mood_cli.stages.fit_flow import FitFlowConfig

    save_resume(run, vars(FitFlowConfig(str(ip_data), str(tmp_path / "f.pt"), str(IP_GRAPH), epochs=3)), {})
    proc = subprocess.run(mood_cmd("fit-flow", ip_data, "--graph", IP_GRAPH, "--epochs", 4, "-o", tmp_path / "f.pt",
                                   "--resume"), capture_output=True, text=True)
    assert proc.returncode == 2 and "other options" in proc.stderr


def test_resume_file_from_before_an_option_existed_still_matches(tmp_path):
    """Older resume files stored unset options as "None" and lack options added since (left unset)."""
    from dataclasses import asdict

    import pytest

    from mood_cli.core.errors import MoodError
    from mood_cli.core.resume import RESUME_FILE, load_resume
    from mood_cli.stages.train_policy import TrainPolicyConfig

    cfg = asdict(TrainPolicyConfig(str(tmp_path / "p.pt"), env="InvertedPendulum-v5", algo="ppo"))
    old_key = {k: str(v) for k, v in cfg.items() if k not in ("quiet", "resume", "device", "ood_cut")}
    torch.save({"format": "mood", "kind": "resume", "key": old_key, "done": 7}, tmp_path / RESUME_FILE)
    assert load_resume(tmp_path, cfg)["done"] == 7
    with pytest.raises(MoodError, match="other options"):  # setting the new option is a different run
        load_resume(tmp_path, {**cfg, "ood_cut": "bootstrap"})


def test_same_seed_same_data_and_metrics(tmp_path):
    for name in ("a", "b"):
        run_collect(CollectConfig(env="InvertedPendulum-v5", episodes=40, output=str(tmp_path / f"{name}.h5"),
                                  seed=7, quiet=True))
    with h5py.File(tmp_path / "a.h5") as fa, h5py.File(tmp_path / "b.h5") as fb:
        for k in fa:
            assert np.array_equal(fa[k][()], fb[k][()]), k
    assert metrics(tmp_path / "a" / "metrics.csv") == metrics(tmp_path / "b" / "metrics.csv")
    other = tmp_path / "c.h5"
    run_collect(CollectConfig(env="InvertedPendulum-v5", episodes=40, output=str(other), seed=8, quiet=True))
    with h5py.File(tmp_path / "a.h5") as fa, h5py.File(other) as fc:
        assert not np.array_equal(fa["observations"][()][:50], fc["observations"][()][:50])
