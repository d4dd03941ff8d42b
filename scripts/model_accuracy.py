"""The model-accuracy table of docs/model_accuracy.md from the runs of scripts/model_accuracy.sh.

    python scripts/model_accuracy.py runs/accuracy [--split other] [--horizons 1,5,10,25,50]
    python scripts/model_accuracy.py runs/fast        # the workflow's eval_model target: its replicates ENV/rR/
    python scripts/model_accuracy.py runs/fast --stat s_median   # the median over starts instead of the mean
    python scripts/model_accuracy.py DATA.h5 --factors WORLD.pt...

For every env, direction (low -> medium, medium -> low) and world, the mean and the spread (min-max) over the
data seeds of the open-loop H-step MAE of s' on the chosen split (``results.csv`` of each ``eval-QUALITY``
folder), as a Markdown table, followed by the goal check: MOOD-CRL's 25-step error against 0.8x the best of
MLP, MLP-next and MOPO, and against MOOD-RL. ``--factors`` prints, for flow worlds, the share of a data set's
tuples that would be cut (log p < c, for the tuple and the transition score) and the share whose factor
(log p(s), log p(a | s), log p(s', r | s, a)) is below its own 1% training quantile.
"""

from __future__ import annotations

import argparse
import csv
import re
import statistics
import sys
from collections import defaultdict
from pathlib import Path

__all__ = ["collect_rows", "factor_shares", "main"]

DIRECTIONS = {"low": "low -> medium", "medium": "medium -> low"}
DATA_SEED = re.compile(r"(?:seed|r)(\d+)")  # scripts/model_accuracy.sh's ENV/seedS/, the workflow's ENV/rR/


Rows = dict[tuple[str, str, str, int], list[tuple[int, float]]]


def collect_rows(root: Path, split: str, stat: str = "s_mae") -> Rows:
    """(env, direction, world, H) -> [(seed, s' error), ...] from every ``ENV/seedS/eval-Q/results.csv`` (or a
    workflow replicate's ``ENV/rS/eval-Q/results.csv``: replicate S collected its data with seed S); ``stat`` is
    the column: ``s_mae`` (the mean over starts), ``s_median``, ``s_p90`` or ``diverged`` (absent from files
    written before it: NaN)."""
    out: Rows = defaultdict(list)
    for path in sorted(root.glob("*/*/eval-*/results.csv")):
        hit = DATA_SEED.fullmatch(path.parts[-3])
        if hit is None:
            continue
        env, seed, q = path.parts[-4], int(hit[1]), path.parts[-2][5:]
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                if r["split"] == split and r["measure"] == "open_loop":
                    out[(env, DIRECTIONS.get(q, q), r["world"], int(r["horizon"]))].append(
                        (seed, float(r.get(stat, "nan"))))
    return out


def factor_shares(data: str, world: str) -> dict[str, float]:
    """Shares of ``data``'s tuples below the flow world's thresholds (see the module)."""
    import torch

    from mood_cli.core.artifacts import load_checkpoint
    from mood_cli.core.fitting import batched
    from mood_cli.data.datasets import load_dataset
    from mood_cli.models.worlds import world_from_checkpoint
    from mood_cli.models.worlds.flow import FACTORS, factor_sums

    blob = load_checkpoint(world, "world")
    w = world_from_checkpoint(blob).eval()
    x = torch.as_tensor(load_dataset(data).tuples())
    with torch.no_grad():
        f = batched(lambda rows: factor_sums(w.flow.log_prob_parts(rows), w.obs_dim, w.act_dim), x)
    c, q = blob["logp_thresholds"], blob["factor_thresholds"]
    out = {"tuple_cut": (f.sum(1) < c["tuple"]).float().mean().item(),
           "transition_cut": (f[:, 2] < c["transition"]).float().mean().item()}
    out.update({f"{k}_below_q01": (f[:, i] < q[k]).float().mean().item() for i, k in enumerate(FACTORS)})
    return out


def _cell(values: list[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.4g}"
    return f"{statistics.mean(values):.4g} ({min(values):.3g}-{max(values):.3g})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--split", default="other", choices=("train", "other"))
    ap.add_argument("--horizons", default="1,5,10,25,50")
    ap.add_argument("--stat", default="s_mae", choices=("s_mae", "s_median", "s_p90", "diverged"),
                    help="the per-start statistic: the mean (default), the median, the 90th percentile, or the "
                         "share of starts diverged (eval-model --diverged)")
    ap.add_argument("--factors", nargs="+", help="flow world checkpoints; ROOT is then a data set")
    args = ap.parse_args(argv)
    if args.factors:
        data, *worlds = [str(args.root), *args.factors]
        for w in worlds:
            print(w, " ".join(f"{k} {v:.3f}" for k, v in factor_shares(data, w).items()))
        return 0
    horizons = [int(h) for h in args.horizons.split(",")]
    rows = collect_rows(args.root, args.split, args.stat)
    if not rows:
        print(f"error: no eval-*/results.csv under {args.root}: run scripts/model_accuracy.sh first", file=sys.stderr)
        return 2
    groups = sorted({(e, d) for e, d, _, _ in rows})
    for env, direction in groups:
        worlds = list(dict.fromkeys(w for e, d, w, _ in rows if (e, d) == (env, direction)))
        seeds = sorted({s for (e, d, _, _), v in rows.items() if (e, d) == (env, direction) for s, _ in v})
        what = {"s_mae": "MAE", "s_median": "median error", "s_p90": "90th-percentile error",
                "diverged": "share of starts diverged"}[args.stat]
        print(f"\n{env}, {direction}, {args.split} split, data seeds {', '.join(map(str, seeds))}: open-loop {what} "
              "of s' at step H over the starts, mean (min-max) over seeds\n")
        print("| world | " + " | ".join(f"H={h}" for h in horizons) + " |")
        print("|---|" + "---|" * len(horizons))
        for w in worlds:
            cells = [_cell([v for _, v in rows.get((env, direction, w, h), [])]) if rows.get((env, direction, w, h))
                     else "" for h in horizons]
            print(f"| {w} | " + " | ".join(cells) + " |")
        if 25 in horizons and (env, direction, "MOOD-CRL", 25) in rows:
            def mean25(w: str, key: tuple[str, str] = (env, direction)) -> float | None:
                v = rows.get((*key, w, 25))
                return statistics.mean(x for _, x in v) if v else None
            crl = mean25("MOOD-CRL")
            base = [(w, m) for w in ("MLP", "MLP-next", "MOPO") if (m := mean25(w)) is not None]
            best = min(base, key=lambda t: t[1]) if base else None
            rl = mean25("MOOD-RL")
            if best is not None:
                print(f"\nH=25: MOOD-CRL {crl:.4g} / best baseline {best[0]} {best[1]:.4g} = {crl / best[1]:.3g} "
                      f"(goal <= 0.8: {'met' if crl <= 0.8 * best[1] else 'not met'})"
                      + (f"; MOOD-RL {rl:.4g} ({'below' if crl < rl else 'not below'})" if rl is not None else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
