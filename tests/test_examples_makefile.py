"""examples/Makefile: one cell pulls in exactly its shared stages, and the grid OOD experiment runs as one
command at a tiny budget and is not rebuilt by a rerun."""

import os
import shutil
import subprocess
import sys

import pytest

from .conftest import ROOT

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")


def make(*args: str) -> subprocess.CompletedProcess:
    """Run examples/Makefile from the repo root, with make's messages in English."""
    return subprocess.run(["make", "-f", str(ROOT / "examples" / "Makefile"), *args], cwd=ROOT,
                          capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})


def test_one_cell_builds_data_split_flow_world_then_policy(tmp_path):
    out = make("-n", "PRESET=fast", f"ROOT={tmp_path}", "MOOD=mood", f"{tmp_path}/Hopper/ppo-low/MOOD-CRL/seed0.pt")
    assert out.returncode == 0, out.stderr
    cmds = [line.split()[1] for line in out.stdout.splitlines() if line.startswith("mood ")]
    assert cmds == ["collect", "split", "fit-flow", "split", "fit-mapper", "train-policy"]
    assert "--epochs 100" in out.stdout and "--episodes 1500" in out.stdout  # the fast preset's budgets


def test_unpack_regenerates_the_envs_data_sets_before_putting_the_pack_back(tmp_path):
    out = make("-n", "ENVS=Hopper", f"ROOT={tmp_path}", "MOOD=mood", "PYTHON=python", "unpack")
    assert out.returncode == 0, out.stderr
    cmds = [" ".join(line.split()[:2]) for line in out.stdout.splitlines()]
    assert cmds == ["mood collect", "mood split", "mood split", "python scripts/carry_runs.py"]
    assert out.stdout.splitlines()[-1].endswith(f"unpack results/paper-pack {tmp_path}")


@pytest.mark.slow
def test_grid_ood_target_runs_the_experiment_and_a_rerun_does_nothing(tmp_path):
    args = ["grid-ood", f"GRID_ROOT={tmp_path}", "GRID_FLOW_EPOCHS=2", "GRID_MAPPER_EPOCHS=2",
            f"MOOD={sys.executable} -m mood_cli --threads 1"]
    first = make(*args)
    assert first.returncode == 0, first.stdout + first.stderr
    table = (tmp_path / "report" / "grid_errors.md").read_text()
    assert "| CNF | flow |" in table and "| MLP | mlp |" in table
    second = make(*args)
    assert second.returncode == 0 and "Nothing to be done" in second.stdout and "mood_cli" not in second.stdout
