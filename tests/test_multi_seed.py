"""`train-policy --seeds`: several seeds in one process, each seed's run equal to its own `--seed k` run.

In a world model the seeds share each batched model step, so a seed's numbers equal its single run's up
to the rounding of matrix products of another batch size (docs/design.md, "Several seeds in one
process"); a mix-up of generators, reset seeds or rows between seeds would differ by far more.
"""

import csv
import math
import subprocess

import pytest
import torch
import yaml

from mood_cli.core.artifacts import load_checkpoint
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.models.worlds.model_env import ModelEnv, step_together
from mood_cli.stages.configs import TrainPolicyConfig
from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper
from mood_cli.stages.train_policy import run_train_policy
from mood_cli.stages.train_seeds import run_train_seeds

from .test_resume import kill_after_checkpoint, mood_cmd

#: |joint - alone| of a world step's outputs, relative to max(1, |value|): the rounding of a batched matrix
#: product of another size (measured: at most 4e-7 on these worlds; docs/design.md has the paper-sized ones)
STEP_TOL = 1e-5
#: a short run's metrics and weights: the step's rounding carried through a few updates
RUN_TOL = 1e-4


def rows(path):
    with open(path, newline="") as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


def assert_close_runs(a, b, exact=False):
    """Two runs' policy checkpoints (and their run folders' metrics) agree, exactly or to RUN_TOL."""
    ra, rb = rows(a.with_suffix("") / "metrics.csv"), rows(b.with_suffix("") / "metrics.csv")
    sa, sb = (load_checkpoint(p, "policy")["policy_state"] for p in (a, b))
    if exact:
        assert ra == rb and all(torch.equal(sa[k], sb[k]) for k in sa)
        return
    assert len(ra) == len(rb) >= 2 and ra[0].keys() == rb[0].keys()
    for x, y in zip(ra, rb, strict=True):
        for k in x:
            u, v = float(x[k]), float(y[k])
            assert (math.isnan(u) and math.isnan(v)) or math.isclose(u, v, rel_tol=RUN_TOL, abs_tol=RUN_TOL), (k, u, v)
    for k in sa:
        assert torch.allclose(sa[k], sb[k], rtol=RUN_TOL, atol=RUN_TOL), k


@pytest.fixture(scope="module")
def mopo_world(ip_data, tmp_path_factory):
    out = tmp_path_factory.mktemp("mopo") / "mopo.pt"
    run_fit_mapper(FitMapperConfig(str(ip_data), str(out), kind="mopo", epochs=2, quiet=True))
    return out


@pytest.mark.parametrize("which", ["flow", "mopo"])
def test_one_joint_world_step_is_each_envs_own_step(which, ip_world, mopo_world):
    """Three envs of one world, reset with their own seeds: step_together's rows are each env's own step's,
    MOPO's samples included (each env draws from its own generator)."""
    blob = load_checkpoint(ip_world if which == "flow" else mopo_world, "world")
    world = world_from_checkpoint(blob)
    make = lambda: [ModelEnv(world, blob["start_states"]) for _ in range(3)]  # noqa: E731
    joint, alone = make(), make()
    sizes = [3, 17, 40]
    for envs in (joint, alone):
        for k, (env, n) in enumerate(zip(envs, sizes, strict=True)):
            env.reset(n, seed=100 + k)
    gen = torch.Generator().manual_seed(0)
    worst = 0.0
    for _ in range(5):
        idxs = [torch.arange(n) for n in sizes]
        acts = [torch.rand(n, world.act_dim, generator=gen) * 6 - 3 for n in sizes]
        together = step_together(joint, idxs, acts)
        for env, idx, a, res in zip(alone, idxs, acts, together, strict=True):
            own = env.step(idx, a)
            for x, y in ((res.obs, own.obs), (res.reward, own.reward)):
                worst = max(worst, float(((x - y).abs() / y.abs().clamp(min=1)).max()))
            assert torch.equal(res.terminated, own.terminated) and torch.equal(res.ood, own.ood)
    assert worst <= STEP_TOL
    with pytest.raises(ValueError, match="share one world"):
        step_together([joint[0], ModelEnv(world_from_checkpoint(blob), blob["start_states"])], idxs[:2], acts[:2])


@pytest.mark.parametrize("algo, budget", [("reinforce", {"batch_episodes": 10}), ("ppo", {"batch_episodes": 5})])
def test_seeds_in_one_process_equal_each_seed_alone(algo, budget, ip_world, tmp_path):
    common = {"world": str(ip_world), "algo": algo, "episodes": 40, "eval_every": 20, "eval_episodes": 2,
              "max_steps": 40, "quiet": True, **budget}
    results = run_train_seeds(TrainPolicyConfig(output=str(tmp_path / "joint.pt"), seeds=(0, 2, 5), **common))
    assert [r.output for r in results] == [tmp_path / "joint" / f"seed{k}.pt" for k in (0, 2, 5)]
    returns = set()
    for k, res in zip((0, 2, 5), results, strict=True):
        alone = tmp_path / "alone" / f"seed{k}.pt"
        single = run_train_policy(TrainPolicyConfig(output=str(alone), seed=k, **common))
        assert_close_runs(alone, res.output)
        assert res.final_real_return == pytest.approx(single.final_real_return, rel=RUN_TOL)
        run = res.output.with_suffix("")
        assert {p.name for p in run.iterdir()} >= {"config.yaml", "metrics.csv", "log.txt", "result.json"}
        a, b = (yaml.safe_load((p.with_suffix("") / "config.yaml").read_text()) for p in (alone, res.output))
        assert a.pop("output") != b.pop("output") and a == b and b["seed"] == k and b["seeds"] is None
        returns.add(res.final_real_return)
    assert len(returns) > 1  # the seeds are different runs
    if algo == "reinforce":  # the same --seeds command reproduces itself exactly
        again = run_train_seeds(TrainPolicyConfig(output=str(tmp_path / "again.pt"), seeds=(0, 2, 5), **common))
        for a, b in zip(results, again, strict=True):
            assert_close_runs(a.output, b.output, exact=True)


def test_online_seeds_run_one_after_another_exactly_as_alone(tmp_path):
    common = {"env": "InvertedPendulum-v5", "episodes": 20, "batch_episodes": 10, "eval_every": 10,
              "eval_episodes": 2, "quiet": True}
    run_train_seeds(TrainPolicyConfig(output=str(tmp_path / "online"), seeds=(1, 0), **common))
    for k in (0, 1):
        run_train_policy(TrainPolicyConfig(output=str(tmp_path / f"alone{k}.pt"), seed=k, **common))
        assert_close_runs(tmp_path / f"alone{k}.pt", tmp_path / "online" / f"seed{k}.pt", exact=True)


def test_a_killed_seeds_run_resumes_each_seed(ip_world, tmp_path):
    base = ["train-policy", "--world", ip_world, "--algo", "ppo", "--episodes", 120, "--batch-episodes", 4,
            "--eval-every", 4, "--eval-episodes", 2, "--max-steps", 30, "--seeds", "0,1", "-q"]
    subprocess.run(mood_cmd(*base, "-o", tmp_path / "full.pt"), check=True, capture_output=True)
    assert kill_after_checkpoint([*base, "-o", tmp_path / "cut.pt"], tmp_path / "cut" / "seed1")
    assert not (tmp_path / "cut" / "seed1.pt").exists()
    subprocess.run(mood_cmd(*base, "-o", tmp_path / "cut.pt", "--resume"), check=True, capture_output=True)
    for k in (0, 1):
        assert "resumed after" in (tmp_path / "cut" / f"seed{k}" / "log.txt").read_text()
        assert not (tmp_path / "cut" / f"seed{k}" / "resume.pt").exists()
        assert_close_runs(tmp_path / "full" / f"seed{k}.pt", tmp_path / "cut" / f"seed{k}.pt")


@pytest.mark.parametrize("args, needle", [
    (["--seed", "3", "--seeds", "0,1"], "--seed 3 and --seeds both given"),
    (["--seeds", "0,0"], "must be distinct"),
    (["--seeds", "0,x"], "comma-separated integers"),
])
def test_bad_seeds_are_one_error_line(args, needle, tmp_path):
    proc = subprocess.run(mood_cmd("train-policy", "--env", "InvertedPendulum-v5", *args, "-o", tmp_path / "p.pt"),
                          capture_output=True, text=True)
    assert proc.returncode == 2 and needle in proc.stderr and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert not any(tmp_path.iterdir())
