"""Why a flow world's open-loop rollouts diverge: what each diverging rollout looked like at the step it left.

    python scripts/flow_tail.py WORLD.pt --data TRAIN.h5 --other OTHER.h5 [--horizon 25] [--starts 500]
        [--diverged 10] [--seed 0] [--json OUT.json]

Replays ``eval-model``'s open loop (the same seeded starts on ``--other``, the data's actions from the data's
state) through the flow world's own pieces, ``u~, trace = F(s, a, s, 0)``, ``u = G(u~)``,
``x^ = F^-1(u | trace)``, and records at every step of every start:

- ``box``: how far the state fed back in lies outside the training split's range of next states, in
  standard deviations (0 inside);
- ``u``: the largest ``|u_i|`` of the mapper's output over the (s', r) coordinates (the base distribution is a
  standard normal: beyond 4 is outside its typical set);
- ``log_scale``: the smallest log-scale of the inverse's affine layers over the (s', r) coordinates (the
  inverse divides by ``exp(log_scale)``; zuko's bound is -6.91, a factor 1000 a layer);
- ``cut``: whether the step's ``log p`` is below the world's threshold ``c`` (the OOD cut would end a policy
  episode there).

A start diverges as in ``eval-model --diverged`` (some dimension's error above ``k`` training standard
deviations at step H). For each diverging start the script takes the first step whose error crosses that line
and prints the shares of diverging starts whose state had left the box by then, whose ``u`` or ``log_scale``
were extreme at that step, and whose divergence the cut would have caught, beside the same shares over every
step of the starts that did not diverge.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
import torch

from mood_cli.core.artifacts import load_checkpoint
from mood_cli.data.datasets import load_dataset
from mood_cli.models.flows import TupleFlow
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.models.worlds.flow import FlowWorld, perturbed
from mood_cli.stages.eval_model import consecutive_run, next_state_spread


@torch.no_grad()
def traced_step(world: FlowWorld, s: torch.Tensor, a: torch.Tensor) -> dict[str, torch.Tensor]:
    """One prediction of ``world`` with the quantities above (FlowWorld.predict_factors, unrolled)."""
    n, m = world.obs_dim, world.act_dim
    flow: TupleFlow = world.flow
    u_tilde, trace = flow.encode_trace(perturbed(s, a))
    u = world.mapper(u_tilde)
    y, min_ls = u, torch.full((len(s),), float("inf"))
    ladj = torch.zeros_like(u)
    for made, params in zip(reversed(flow.layer_weights()), reversed(trace), strict=True):
        y, log_scale = flow._solve(made, y, params, world.passes)
        ladj = ladj + log_scale
        min_ls = torch.minimum(min_ls, log_scale[:, n + m:].amin(1))
    x_hat = flow.destandardize(y)
    log_p = flow._parts(u, ladj).sum(-1)
    return {"next": x_hat[:, n + m:2 * n + m], "u": u[:, n + m:].abs().amax(1), "log_scale": min_ls,
            "log_p": log_p}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("world")
    ap.add_argument("--data", required=True, help="the world's training split")
    ap.add_argument("--other", required=True, help="the split the rollouts start from")
    ap.add_argument("--horizon", type=int, default=25)
    ap.add_argument("--starts", type=int, default=500)
    ap.add_argument("--diverged", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    blob = load_checkpoint(args.world, "world")
    world = world_from_checkpoint(blob).eval()
    if not isinstance(world, FlowWorld) or not world.separable:
        print(f"error: {args.world} is not a flow world with a masked flow", file=sys.stderr)
        return 2
    train, other = load_dataset(args.data), load_dataset(args.other)
    sigma = next_state_spread(train)
    lo = torch.as_tensor(train.next_observations.min(0))
    hi = torch.as_tensor(train.next_observations.max(0))
    c = blob.get("logp_threshold")
    run = consecutive_run(other)
    ok = np.flatnonzero(run >= args.horizon)
    pick = np.sort(np.random.default_rng(args.seed).choice(ok, size=min(args.starts, len(ok)), replace=False))
    s = torch.as_tensor(other.observations[pick])
    steps = []  # per step: box (before the step), u, log_scale, cut, error
    for k in range(args.horizon):
        box = (torch.relu(lo - s) + torch.relu(s - hi)).div(sigma).amax(1)
        out = traced_step(world, s, torch.as_tensor(other.actions[pick + k]))
        nxt = out["next"]
        good = torch.isfinite(nxt).all(1) & (nxt.abs() <= 1e6).all(1)
        nxt = torch.where(good[:, None], nxt, s)
        err = ((nxt - torch.as_tensor(other.next_observations[pick + k])).abs() / sigma).amax(1)
        cut = out["log_p"] < c if c is not None else torch.zeros(len(s), dtype=torch.bool)
        steps.append({"box": box, "u": out["u"], "log_scale": out["log_scale"], "cut": cut | ~good, "err": err})
        s = nxt
    err = torch.stack([st["err"] for st in steps], 1)  # (K, H)
    div = err[:, -1] > args.diverged
    first = torch.where(err > args.diverged, torch.arange(args.horizon), args.horizon).amin(1)
    tests = {
        "state outside the training box (> 1 sd) when it diverged": lambda st: st["box"] > 1,
        "mapper output |u| > 4 (outside the base's typical set)": lambda st: st["u"] > 4,
        "an inverse log-scale < -4.6 (a layer dividing by > 100)": lambda st: st["log_scale"] < -4.6,
        "the OOD cut (log p < c) at or before that step": lambda st: st["cut"],
    }
    idx = torch.nonzero(div).flatten().tolist()
    summary: dict[str, object] = {"world": args.world, "starts": len(pick), "horizon": args.horizon,
                                  "diverged": float(div.float().mean()), "threshold_c": c, "shares": {}}
    print(f"{args.world}: {int(div.sum())} of {len(pick)} starts diverged at H={args.horizon} "
          f"({div.float().mean():.1%}); first diverged step median "
          f"{int(first[div].median()) if div.any() else '-'}")
    print("| at the first diverged step | diverging starts | every step of the others |\n|---|---|---|")
    for name, test in tests.items():
        if name.startswith("the OOD cut"):  # any cut up to and including the first diverged step
            hit = [bool(torch.stack([test(steps[k])[i] for k in range(int(first[i]) + 1)]).any()) for i in idx]
        else:
            hit = [bool(test(steps[int(first[i])])[i]) for i in idx]
        base = torch.cat([test(st)[~div] for st in steps]).float().mean().item() if (~div).any() else float("nan")
        share = float(np.mean(hit)) if hit else float("nan")
        summary["shares"][name] = {"diverging": share, "others": base}
        print(f"| {name} | {share:.1%} | {base:.1%} |")
    u_med = [float(steps[int(first[i])]["u"][i]) for i in idx]
    ls_med = [float(steps[int(first[i])]["log_scale"][i]) for i in idx]
    if idx:
        print(f"diverging starts at their first diverged step: |u| median {np.median(u_med):.2f}, smallest "
              f"log-scale median {np.median(ls_med):.2f}")
        summary["u_median"], summary["log_scale_median"] = float(np.median(u_med)), float(np.median(ls_med))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(summary, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
