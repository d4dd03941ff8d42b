"""The table of ``scripts/state_box_sweep.sh``: each margin's H-step open-loop error on the other split.

    python scripts/state_box_table.py runs/fast/Hopper/r0 [--horizon 25] [--split other]

One row per margin and world: the mean, median and 90th percentile over the starts of the s' error, the share
of starts diverged and the share cut by the box or unusable, read from ``box-sweep/mM/eval-low.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def rows(replicate: Path, horizon: int, split: str) -> list[tuple[str, str, dict]]:
    out = []
    for path in sorted((replicate / "box-sweep").glob("m*/eval-low.json"),
                       key=lambda p: (p.parent.name != "moff", float(p.parent.name[1:]) if p.parent.name != "moff"
                                      else 0.0)):
        for r in json.loads(path.read_text())["rows"]:
            if r["split"] == split and r["measure"] == "open_loop" and r["horizon"] == horizon:
                out.append((path.parent.name[1:], r["world"], r))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("replicate", type=Path)
    ap.add_argument("--horizon", type=int, default=25)
    ap.add_argument("--split", default="other", choices=("train", "other"))
    args = ap.parse_args(argv)
    found = rows(args.replicate, args.horizon, args.split)
    if not found:
        print(f"error: no box-sweep/m*/eval-low.json under {args.replicate}: run scripts/state_box_sweep.sh",
              file=sys.stderr)
        return 2
    print(f"{args.replicate}, {args.split} split, H={args.horizon}\n")
    print("| margin | world | mean | median | p90 | diverged | cut or unusable |\n|---|---|---|---|---|---|---|")
    for margin, world, r in found:
        print(f"| {margin} | {world} | {r['s_mae']:.4g} | {r['s_median']:.4g} | {r['s_p90']:.4g} | "
              f"{r['diverged']:.1%} | {r['unusable']:.1%} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
