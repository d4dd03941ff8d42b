"""examples/Makefile: one env, one method and one replicate chained from data to evaluation with
workflow/config.yaml's budgets and method options, and the grid OOD experiment as one command at a tiny budget
that a rerun does not rebuild."""

import os
import shutil
import subprocess
import sys

import pytest
import yaml

from .conftest import ROOT

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="needs GNU make")


def make(*args: str) -> subprocess.CompletedProcess:
    """Run examples/Makefile from the repo root, with make's messages in English."""
    return subprocess.run(["make", "-f", str(ROOT / "examples" / "Makefile"), *args], cwd=ROOT,
                          capture_output=True, text=True, env={**os.environ, "LC_ALL": "C"})


def commands(*args: str) -> list[str]:
    """The mood commands ``make -n`` would run (budgets read with this interpreter)."""
    out = make("-n", "MOOD=mood", f"PYTHON={sys.executable}", *args)
    assert out.returncode == 0, out.stderr
    return [line for line in out.stdout.splitlines() if line.startswith("mood ")]


def test_one_chain_builds_data_splits_flow_world_policy_then_evaluates(tmp_path):
    cmds = commands("PRESET=fast", f"ROOT={tmp_path}", "ENV=Hopper", "SETTING=ppo-low")
    assert [c.split()[1] for c in cmds] == ["collect", "split", "fit-flow", "split", "fit-mapper", "train-policy",
                                            "evaluate"]
    assert cmds[-1] == (f"mood evaluate {tmp_path}/Hopper/r0/ppo-low/MOOD-CRL/seed0.pt --episodes 20 "
                        f"--json {tmp_path}/Hopper/r0/ppo-low/MOOD-CRL/seed0.eval.json")  # the workflow's path
    assert "--graph graphs/hopper.yaml --target delta --epochs 100 --seed 0" in cmds[2]
    assert "--algo ppo --episodes 1500 " in cmds[5] and cmds[5].endswith(" --seed 0 -o " + cmds[-1].split()[2])
    assert "--ood-cut terminal --ood-score tuple --eval-every 100 --eval-episodes 20" in cmds[5]
    assert all("--resume" in c for c in cmds if c.split()[1] in ("fit-flow", "fit-mapper", "train-policy"))


@pytest.mark.parametrize("var", ["REPLICATE", "SEED"])
def test_replicate_r_collects_its_own_data_and_seeds_every_stage_with_r(tmp_path, var):
    cmds = commands("PRESET=tiny", f"ROOT={tmp_path}", "METHOD=MLP", f"{var}=2")
    assert cmds[0] == (f"mood collect --env InvertedPendulum-v5 --episodes 150 --seed 2 -q "
                       f"-o {tmp_path}/InvertedPendulum/r2/data.h5")
    assert all("--seed 2 " in c and f"{tmp_path}/InvertedPendulum/r2/" in c for c in cmds if c.split()[1] != "evaluate")
    assert "--kind mlp --target delta" in cmds[3] and cmds[-1].startswith(
        f"mood evaluate {tmp_path}/InvertedPendulum/r2/reinforce-low/MLP/seed2.pt ")
    assert "--kind mlp --target next" in commands("PRESET=tiny", f"ROOT={tmp_path}", "METHOD=MLP", "MLP_TARGET=next")[3]


@pytest.mark.parametrize("preset", ["paper", "fast", "tiny"])
def test_the_budgets_are_the_presets_of_the_workflow_config(tmp_path, preset):
    b = yaml.safe_load((ROOT / "workflow" / "config.yaml").read_text())["presets"][preset]
    cmds = commands(f"PRESET={preset}", f"ROOT={tmp_path}", "METHOD=MOOD-RL", "SETTING=reinforce-medium")
    assert f"--episodes {b['collect_episodes']} --seed 0" in cmds[0]
    low = f"--episodes {b['low_episodes']}" if b["low_episodes"] else "--quality low"
    rows = f" --max-rows {b['max_rows']}" if b["max_rows"] else ""
    assert any(f"{low}{rows} --seed 0 -o {tmp_path}/InvertedPendulum/r0/low.h5" in " ".join(c.split()) for c in cmds)
    assert f"--no-graph --target {b['flow_target']} --epochs {b['flow_epochs']} " in cmds[2]
    assert f"--logp-quantile {b['logp_quantile']} --epochs {b['mapper_epochs']} --test " \
           f"{tmp_path}/InvertedPendulum/r0/low.h5" in cmds[4]
    assert f"--algo reinforce --episodes {b['reinforce_episodes']} " in cmds[5]
    assert f"--eval-every {b['eval_every']} --eval-episodes {b['eval_episodes']} " in cmds[5]
    assert b["eval_episodes"] >= 20  # every evaluation of the final score has at least 20 episodes
    assert f"--episodes {b['evaluate_episodes']} --json" in cmds[6]
    assert f"--epochs {b['flow_epochs'] + 1} " in commands(f"PRESET={preset}", f"ROOT={tmp_path}", "METHOD=MOOD-RL",
                                                           f"FLOW_EPOCHS={b['flow_epochs'] + 1}")[2]


def test_an_unknown_preset_env_or_method_stops_with_one_message():
    for arg, message in [("PRESET=slow", "cannot read PRESET 'slow'"), ("ENV=Ant", "ENV 'Ant'"),
                         ("METHOD=Online", "METHOD must be MOOD-CRL, MOOD-RL, MOPO or MLP"),
                         ("SETTING=ppo", "SETTING must be ALGO-QUALITY"),
                         ("REPLICATE=one", "REPLICATE must be a whole number")]:
        out = make("-n", f"PYTHON={sys.executable}", arg)
        assert out.returncode != 0 and message in out.stderr, out.stderr


def test_several_policy_seeds_train_in_one_process_with_the_workflow_paths(tmp_path):
    one = commands("PRESET=tiny", f"ROOT={tmp_path}", "POLICY_SEEDS=3")
    assert "--seed 3 -o " + f"{tmp_path}/InvertedPendulum/r0/reinforce-low/MOOD-CRL/seed3.pt" in one[5]
    cmds = commands("PRESET=tiny", f"ROOT={tmp_path}", "REPLICATE=1", "POLICY_SEEDS=4,5,6")
    train = [c for c in cmds if c.split()[1] == "train-policy"]
    folder = f"{tmp_path}/InvertedPendulum/r1/reinforce-low/MOOD-CRL"
    assert len(train) == 1 and train[0].endswith(f" --seeds 4,5,6 -o {folder}.pt")
    assert [c.split()[2] for c in cmds if c.split()[1] == "evaluate"] == [f"{folder}/seed{k}.pt" for k in (4, 5, 6)]
    out = make("-n", f"PYTHON={sys.executable}", "POLICY_SEEDS=0,x")
    assert out.returncode != 0 and "POLICY_SEEDS must be whole numbers" in out.stderr


@pytest.mark.slow
def test_policy_seeds_write_each_seeds_run_and_a_rerun_does_nothing(tmp_path):
    args = ["PRESET=tiny", f"ROOT={tmp_path}", "POLICY_SEEDS=0,1", f"MOOD={sys.executable} -m mood_cli --threads 1",
            f"PYTHON={sys.executable}"]
    first = make(*args)
    assert first.returncode == 0, first.stdout + first.stderr
    assert first.stdout.count(" train-policy ") == 1
    folder = tmp_path / "InvertedPendulum" / "r0" / "reinforce-low" / "MOOD-CRL"
    for k in (0, 1):
        assert (folder / f"seed{k}.pt").is_file() and (folder / f"seed{k}.eval.json").is_file()
        assert yaml.safe_load((folder / f"seed{k}" / "config.yaml").read_text())["seed"] == k
    second = make(*args)
    assert second.returncode == 0 and "Nothing to be done" in second.stdout


@pytest.mark.slow
def test_grid_ood_target_runs_the_experiment_and_a_rerun_does_nothing(tmp_path):
    args = ["grid-ood", f"GRID_ROOT={tmp_path}", "GRID_SEEDS=0", "GRID_FLOW_EPOCHS=2", "GRID_MAPPER_EPOCHS=2",
            f"MOOD={sys.executable} -m mood_cli --threads 1", f"PYTHON={sys.executable}"]
    first = make(*args)
    assert first.returncode == 0, first.stdout + first.stderr
    table = (tmp_path / "seed0" / "report" / "grid_errors.md").read_text()
    assert "| CNF | flow |" in table and "| MLP | mlp |" in table and "| MLP-next | mlp |" in table
    assert "unseen_revealable" in (tmp_path / "seed0" / "report" / "grid_errors.csv").read_text()
    second = make(*args)
    assert second.returncode == 0 and "Nothing to be done" in second.stdout and "mood_cli" not in second.stdout
