"""Wall time of `mood train-policy --seeds 0,1,2` against three `--seed k` runs one after another.

    python bench/multi_seed.py [--envs InvertedPendulum-v5 Hopper-v5] [--worlds MOOD-CRL MLP]
                               [--algos ppo reinforce] [--episodes reinforce=1000 ppo=400] [--repeat 1]

Every run is a fresh `mood --threads 1 train-policy` process (start-up included), in paper-sized worlds
fitted for one epoch on 20 episodes (`common.build_worlds`: the speed of a step does not depend on how
well a model is trained). For each env, world and algorithm it times the three single-seed processes one
after another and then the one `--seeds` process, and prints the wall seconds, the CPU seconds (user +
system of the child processes: less sensitive to other work on the machine) and their ratios, and the
ratio of the runs' own clocks (`result.json`'s `wall_s`: training without the process start-up, what the
ratio tends to at larger budgets); with `--repeat N` the median of N rounds. It also reports the largest
difference between a seed's final real return alone and in the joint run, and first, per world, how far
one joint world step's rows are from each env's own step (`step_together` against `ModelEnv.step`, 3 envs
of 3, 17 and 40 or 10 rows each, 20 steps of random actions): the float rounding that separates a joint
run from the single ones (`docs/design.md`, "Several seeds in one process").
Target: the joint run at most 0.6x the three single runs' wall time.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch
from common import ROOT, build_worlds, machine

from mood_cli.models.worlds.model_env import ModelEnv, step_together

SEEDS = (0, 1, 2)


def timed(cmd: list[str]) -> tuple[float, float]:
    """(wall, CPU) seconds of one child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def step_rounding(world: torch.nn.Module, starts: torch.Tensor, sizes: tuple[int, ...],
                  steps: int = 20) -> tuple[float, float]:
    """Max |joint - alone| of s' and r over ``steps`` joint steps of envs with ``sizes`` rows: absolute, and
    relative to max(1, |alone|)."""
    joint, alone = ([ModelEnv(world, starts) for _ in sizes] for _ in range(2))
    for envs in (joint, alone):
        for k, (env, n) in enumerate(zip(envs, sizes, strict=True)):
            env.reset(n, seed=k)
    gen = torch.Generator().manual_seed(0)
    worst_abs = worst_rel = 0.0
    for _ in range(steps):
        idxs = [torch.arange(n) for n in sizes]
        acts = [torch.rand(n, world.act_dim, generator=gen) * 2 - 1 for n in sizes]
        for res, env, idx, a in zip(step_together(joint, idxs, acts), alone, idxs, acts, strict=True):
            own = env.step(idx, a)
            for x, y in ((res.obs, own.obs), (res.reward[:, None], own.reward[:, None])):
                d = (x - y).abs()
                worst_abs = max(worst_abs, float(d.max()))
                worst_rel = max(worst_rel, float((d / y.abs().clamp(min=1)).max()))
    return worst_abs, worst_rel


def result(policy: Path) -> dict:
    return json.loads((policy.with_suffix("") / "result.json").read_text())


def one_round(world: Path, algo: str, episodes: int, eval_every: int, out: Path) -> dict[str, float]:
    base = [sys.executable, "-m", "mood_cli", "--threads", "1", "train-policy", "--world", str(world), "--algo", algo,
            "--episodes", str(episodes), "--eval-every", str(eval_every), "-q"]
    single = [timed([*base, "--seed", str(k), "-o", str(out / "single" / f"seed{k}.pt")]) for k in SEEDS]
    joint = timed([*base, "--seeds", ",".join(map(str, SEEDS)), "-o", str(out / "joint.pt")])
    alone = [result(out / "single" / f"seed{k}.pt") for k in SEEDS]
    together = [result(out / "joint" / f"seed{k}.pt") for k in SEEDS]
    diff = max(abs(a["final_real_return"] - b["final_real_return"]) for a, b in zip(alone, together, strict=True))
    return {"single_wall": sum(w for w, _ in single), "single_cpu": sum(c for _, c in single),
            "joint_wall": joint[0], "joint_cpu": joint[1], "return_diff": diff,
            # the runs' own clocks (run folder opened to finished): training without the process start-up
            "train_ratio": max(b["wall_s"] for b in together) / sum(a["wall_s"] for a in alone)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="+", default=["InvertedPendulum-v5", "Hopper-v5"])
    ap.add_argument("--worlds", nargs="+", default=["MOOD-CRL", "MLP"])
    ap.add_argument("--algos", nargs="+", default=["ppo", "reinforce"])
    ap.add_argument("--episodes", nargs="+", default=["reinforce=1000", "ppo=400"], help="ALGO=N each")
    ap.add_argument("--eval-every", type=int, default=100, help="train-policy's --eval-every (its default)")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--workdir", default=None)
    args = ap.parse_args()
    budgets = {k: int(v) for k, v in (e.split("=") for e in args.episodes)}
    work = Path(args.workdir or tempfile.mkdtemp(prefix="mood-bench-seeds-"))
    print(f"machine: {machine()}; load average {os.getloadavg()[0]:.2f}")
    for env_id in args.envs:
        for kind, (world, starts) in build_worlds(env_id, work / env_id, kinds=tuple(args.worlds)).items():
            for sizes in ((3, 17, 40), (10, 10, 10)):
                d_abs, d_rel = step_rounding(world, starts, sizes)
                print(f"{env_id} {kind}: joint step of {'+'.join(map(str, sizes))} rows against each env alone: "
                      f"max |d| {d_abs:.2g}, relative {d_rel:.2g}")
    print(f"{'env':20s} {'world':9s} {'algo':9s} {'episodes':>8s} {'3 x --seed (wall/cpu s)':>24s} "
          f"{'--seeds (wall/cpu s)':>21s} {'wall ratio':>10s} {'cpu ratio':>9s} {'train ratio':>11s} "
          f"{'max |d return|':>14s}")
    ratios = []
    for env_id in args.envs:
        for kind in args.worlds:
            for algo in args.algos:
                rounds = [one_round(work / env_id / f"{kind}.pt", algo, budgets[algo], args.eval_every,
                                    work / env_id / f"{kind}-{algo}-{r}") for r in range(args.repeat)]
                m = {k: statistics.median(r[k] for r in rounds) for k in rounds[0]}
                ratio = m["joint_wall"] / m["single_wall"]
                ratios.append(ratio)
                print(f"{env_id:20s} {kind:9s} {algo:9s} {budgets[algo]:8d} "
                      f"{m['single_wall']:13.1f} / {m['single_cpu']:6.1f} {m['joint_wall']:12.1f} / "
                      f"{m['joint_cpu']:6.1f} {ratio:10.2f} {m['joint_cpu'] / m['single_cpu']:9.2f} "
                      f"{m['train_ratio']:11.2f} "
                      f"{max(r['return_diff'] for r in rounds):14.3g}", flush=True)
    print(f"wall ratio: median {statistics.median(ratios):.2f}, worst {max(ratios):.2f} (target <= 0.6)")


if __name__ == "__main__":
    main()
