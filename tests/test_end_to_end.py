"""All six stages through the real CLI, on the real env, at a tiny budget."""

import json
import subprocess
import sys

import numpy as np
import torch

from mood_cli.agents.policy import GaussianPolicy
from mood_cli.core.artifacts import load_checkpoint
from mood_cli.data.datasets import load_dataset

from .conftest import IP_GRAPH


def run(*args, cwd):
    proc = subprocess.run([sys.executable, "-m", "mood_cli", "--threads", "1", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_pipeline_on_inverted_pendulum(tmp_path):
    r = tmp_path / "runs" / "ip"
    run("collect", "--env", "InvertedPendulum-v5", "--episodes", 60, "--seed", 0, "-o", r / "data.h5", "-q",
        cwd=tmp_path)
    run("split", r / "data.h5", "--episodes", "0:40", "-o", r / "low.h5", cwd=tmp_path)
    run("split", r / "data.h5", "--episodes", "40:60", "--max-rows", 100, "-o", r / "medium.h5", cwd=tmp_path)
    run("fit-flow", r / "low.h5", "--graph", IP_GRAPH, "--epochs", 2, "--hidden", "16,16", "-o", r / "flow.pt",
        "-q", cwd=tmp_path)
    out = run("fit-mapper", r / "low.h5", "--flow", r / "flow.pt", "--epochs", 2, "--hidden", "32,32",
              "--test", r / "medium.h5", "-o", r / "world.pt", "-q", cwd=tmp_path)
    assert "copy-state" in out.stderr and "test" in out.stderr
    run("train-policy", "--world", r / "world.pt", "--algo", "reinforce", "--episodes", 8, "--batch-episodes", 4,
        "--eval-every", 4, "--eval-episodes", 2, "--max-steps", 50, "--seed", 0, "-o", r / "policy.pt", "-q",
        cwd=tmp_path)
    run("evaluate", r / "policy.pt", "--env", "InvertedPendulum-v5", "--episodes", 3, "--json", r / "eval.json",
        cwd=tmp_path)
    rep = run("report", r / "policy", "--data", r / "low.h5", "--random-episodes", 2, "-o", r / "report",
              cwd=tmp_path)
    assert "Random policy" in rep.stdout and "Best 10% of data" in rep.stdout and "MOOD-CRL (reinforce)" in rep.stdout
    assert (r / "report" / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"

    # every artifact is real and carries its provenance
    assert len(load_dataset(r / "medium.h5")) == 100
    flow = load_checkpoint(r / "flow.pt", "flow")
    assert flow["adjacency"].shape == (10, 10) and flow["provenance"]["inputs"]["data"]["sha256"]
    assert flow["provenance"]["versions"]["torch_threads"] == "1"  # a large fit's bits can depend on it
    world = load_checkpoint(r / "world.pt", "world")
    assert world["one_step_errors"]["test"]["rows"] == 100 and np.isfinite(world["logp_threshold"])
    policy_blob = load_checkpoint(r / "policy.pt", "policy")
    policy = GaussianPolicy.from_checkpoint(policy_blob)
    assert policy.act(torch.zeros(2, 4)).shape == (2, 1)
    ev = json.loads((r / "eval.json").read_text())
    assert ev["episodes"] == 3 and len(ev["returns"]) == 3
    # run folders with config, metrics and a log
    for stage in ("data", "flow", "world", "policy"):
        assert (r / stage / "config.yaml").is_file() and (r / stage / "metrics.csv").is_file()
    rows = (r / "policy" / "metrics.csv").read_text().splitlines()
    assert rows[0].split(",")[:4] == ["wall_s", "episodes", "real_return", "real_return_se"]
    assert len(rows) == 1 + 3  # evaluations at 0, 4 and 8 episodes
    assert "truncation_rate" in rows[0]
