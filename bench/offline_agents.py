"""Gradient steps per second of the offline agents (IQL, TD3+BC, CQL) at their published defaults (batch 256,
256 x 256 networks), on the real InvertedPendulum-v5 data of ``mood collect``, at one and two torch threads.

    OMP_NUM_THREADS=2 .venv/bin/python bench/offline_agents.py --data runs/bench-offline/low.h5
    .venv/bin/python bench/offline_agents.py --data low.h5 --threads 1 --seconds 10

Each figure is the median of ``--repeat`` timings of ``agent.train(n)`` after a warm-up, ``n`` the number of steps
that take at least ``--seconds`` (``OMP_NUM_THREADS`` must allow the largest ``--threads``). The floating-point
work per step is printed beside it (the matrix products of the forward and backward passes), so a figure can be
read against the machine's matrix-product rate, also measured (a 256 x 256 x 256 product at one thread).
"""

from __future__ import annotations

import argparse
import time

import torch
from common import machine

from mood_cli.agents.configs import CQLConfig, IQLConfig, TD3BCConfig
from mood_cli.agents.cql import CQL
from mood_cli.agents.iql import IQL
from mood_cli.agents.td3bc import TD3BC
from mood_cli.data.datasets import load_dataset

AGENTS = {"iql": (IQL, IQLConfig), "td3bc": (TD3BC, TD3BCConfig), "cql": (CQL, CQLConfig)}


def matmul_gflops() -> float:
    a, w = torch.randn(256, 256), torch.randn(256, 256)
    for _ in range(20):
        a @ w
    n, t = 400, time.perf_counter()
    for _ in range(n):
        a @ w
    return 2 * 256**3 * n / (time.perf_counter() - t) / 1e9


def gflop_per_step(algo: str, obs: int, act: int, hidden: int = 256, batch: int = 256, actions: int = 10) -> float:
    """The matrix products of one step (forward 1x, backward 2x where weights learn), in GFLOP: what bounds it."""
    layer = 2 * batch * hidden * hidden  # one hidden-to-hidden product on the batch
    small = 2 * batch * hidden * (obs + act + 1)  # the input and output layers, together
    net = layer + small
    if algo == "iql":  # target Q x2, V(s'), V(s) fwd+bwd, Q x2 fwd+bwd, actor fwd+bwd
        units = 2 + 1 + 3 + 2 * 3 + 3
    elif algo == "td3bc":  # target actor, target Q x2, Q x2 fwd+bwd; every 2nd step actor fwd+bwd, Q1 fwd+bwd
        units = 1 + 2 + 6 + (3 + 2) / 2
    else:  # actor fwd+bwd, Q x2 at pi fwd+bwd, target actor + Q x2, Q x2 at data and 3N sampled fwd+bwd, 2N actor
        units = 3 + 2 * 2 + 1 + 2 + 2 * 3 * (1 + 3 * actions) + 2 * actions
    return units * net / 1e9


def steps_per_second(algo: str, data, seconds: float, repeat: int) -> float:
    cls, cfg_cls = AGENTS[algo]
    torch.manual_seed(0)
    agent = cls(data, [-3.0], [3.0], cfg_cls(), "cpu", 1_000_000)
    gen = torch.Generator().manual_seed(0)
    agent.train(3, gen)
    n = 1
    while True:  # the fewest steps that take `seconds`
        t = time.perf_counter()
        agent.train(n, gen)
        if time.perf_counter() - t >= seconds:
            break
        n *= 2
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        agent.train(n, gen)
        times.append(n / (time.perf_counter() - t))
    return sorted(times)[len(times) // 2]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, help="an InvertedPendulum-v5 data set (mood collect, mood split)")
    p.add_argument("--threads", default="1,2", help="torch thread counts, comma-separated")
    p.add_argument("--algos", default="iql,td3bc,cql")
    p.add_argument("--seconds", type=float, default=5.0, help="minimum seconds per timing")
    p.add_argument("--repeat", type=int, default=3)
    args = p.parse_args()
    data = load_dataset(args.data)
    torch.set_num_threads(1)
    print(f"{machine()}; {len(data)} transitions; 256 x 256 products at 1 thread: {matmul_gflops():.0f} GFLOP/s")
    print("| agent | GFLOP per step | " + " | ".join(f"steps/s, {t} thread{'s' * (t != '1')}"
                                                 for t in args.threads.split(",")) + " |")
    print("|---|---|" + "---|" * len(args.threads.split(",")))
    for algo in args.algos.split(","):
        cells = []
        for t in args.threads.split(","):
            torch.set_num_threads(int(t))
            cells.append(f"{steps_per_second(algo, data, args.seconds, args.repeat):.0f}")
        print(f"| {algo} | {gflop_per_step(algo, data.obs_dim, data.act_dim):.2f} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
