"""``fit-flow``'s samples per second against a bare training loop of the same flow on the same data.

    python bench/fit_overhead.py [--env InvertedPendulum-v5] [--episodes 300] [--epochs 5]

The bare loop is the least a fit can do: shuffle, standardise, add the noise, log_prob,
backward, Adam step. The stage adds loading, the held-out split, per-epoch evaluation, metrics,
progress and the checkpoint. Target: at most 1.2x slower.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch
from common import GRAPHS, ROOT, machine

from mood_cli.data.datasets import load_dataset
from mood_cli.graphs.format import load_graph
from mood_cli.models.flows import TupleFlow
from mood_cli.models.layers import standardization
from mood_cli.stages.collect import CollectConfig, run_collect
from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow


def bare_loop(x: torch.Tensor, adjacency: torch.Tensor, epochs: int, batch: int) -> float:
    torch.manual_seed(0)
    mean, std = standardization(x)
    flow = TupleFlow(x.shape[1], adjacency, mean=mean, std=std)
    opt = torch.optim.Adam(flow.parameters(), lr=1e-4, weight_decay=1e-5)
    z_all = flow.standardize(x)
    t = time.perf_counter()
    for _ in range(epochs):
        for rows in torch.randperm(len(x)).split(batch):
            z = z_all[rows]
            loss = -flow.log_prob_standardized(z + 0.05 * torch.randn_like(z)).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="InvertedPendulum-v5")
    ap.add_argument("--episodes", type=int, default=1500)
    ap.add_argument("--epochs", type=int, default=5)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    work = Path(tempfile.mkdtemp(prefix="mood-bench-"))
    data = work / "data.h5"
    run_collect(CollectConfig(env=args.env, episodes=args.episodes, output=str(data), quiet=True))
    d = load_dataset(data)
    graph = ROOT / "graphs" / GRAPHS[args.env]
    x = torch.as_tensor(d.tuples())
    n_train = len(x) - int(0.1 * len(x))
    adjacency = load_graph(graph).adjacency()
    bare_loop(x[:n_train], adjacency, 1, 1024)  # warm-up: first-call costs belong to neither side
    t_bare, t_stage = [], []
    for i in range(2):  # alternate, so drifting machine speed hits both sides alike
        t_bare.append(bare_loop(x[:n_train], adjacency, args.epochs, 1024))
        t = time.perf_counter()
        run_fit_flow(FitFlowConfig(str(data), str(work / f"flow{i}.pt"), str(graph), epochs=args.epochs, quiet=True))
        t_stage.append(time.perf_counter() - t)
    t_bare, t_stage = min(t_bare), min(t_stage)
    rate_bare, rate_stage = n_train * args.epochs / t_bare, n_train * args.epochs / t_stage
    print(f"{args.env}: {len(x)} tuples ({n_train} trained on), {args.epochs} epochs, batch 1024")
    print(f"bare loop   {rate_bare:12,.0f} samples/s")
    print(f"fit-flow    {rate_stage:12,.0f} samples/s   ({t_stage / t_bare:.2f}x the bare loop's time, "
          "including start-up and the final checkpoint)")


if __name__ == "__main__":
    main()
