"""The causal flow's inverse against the dense (no-graph) flow's, same sizes.

    python bench/flow_inverse.py [--env Walker2d-v5] [--batch 4096]

Both flows have 5 MAF layers with (64, 64, 64) conditioners over the env's tuple
(D = 2|s| + |a| + 1); the causal one uses the shipped graph, whose inverse needs one pass per
topological generation, the dense one D passes. Also times MOOD-CRL's own decode, which starts
each layer at F(s, a, s, 0)'s trace and solves only the (s', r) generations.
Target: causal inverse at least 10x faster.
"""

from __future__ import annotations

import argparse

import torch
from common import GRAPHS, ROOT, best_of, machine

from mood_cli.envs.real import env_facts
from mood_cli.graphs.format import load_graph
from mood_cli.models.flows import TupleFlow
from mood_cli.models.worlds.flow import output_generations


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="Walker2d-v5")
    ap.add_argument("--batch", type=int, default=4096)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    facts = env_facts(args.env)
    graph = load_graph(ROOT / "graphs" / GRAPHS[args.env])
    D = 2 * facts["obs_dim"] + facts["act_dim"] + 1
    torch.manual_seed(0)
    causal, dense = TupleFlow(D, graph.adjacency()), TupleFlow(D, None)
    u = torch.randn(args.batch, D)
    first = facts["obs_dim"] + facts["act_dim"]
    with torch.inference_mode():
        t_dense = best_of(lambda: dense.decode(u), repeat=3)
        t_causal = best_of(lambda: causal.decode(u), repeat=5)
        x = causal.decode(u)
        _, trace = causal.encode_trace(x)
        passes = output_generations(causal.adjacency, first)
        t_near = best_of(lambda: causal.decode_near(u, trace, passes), repeat=5)
        t_fwd = best_of(lambda: causal.log_prob(x), repeat=5)
        t_fwd_dense = best_of(lambda: dense.log_prob(x), repeat=5)
    print(f"{args.env}: D = {D}, batch {args.batch}, 5 layers (64, 64, 64)")
    print(f"{'':34s} {'passes':>6s} {'ms':>9s} {'speed-up':>9s}")
    print(f"{'dense flow inverse (MOOD-RL)':34s} {dense.passes:6d} {t_dense * 1e3:9.2f} {1.0:8.1f}x")
    print(f"{'causal flow inverse':34s} {causal.passes:6d} {t_causal * 1e3:9.2f} {t_dense / t_causal:8.1f}x")
    print(f"{'causal inverse from trace (s, r)':34s} {passes:6d} {t_near * 1e3:9.2f} {t_dense / t_near:8.1f}x")
    print(f"{'log_prob causal / dense':34s} {1:6d} {t_fwd * 1e3:9.2f} {t_fwd_dense / t_fwd:8.1f}x (dense/causal)")


if __name__ == "__main__":
    main()
