"""The support box against the baselines, per env over its replicates: what ``scripts/state_box_sweep.sh`` measured.

    python scripts/state_box_goals.py runs/fast results/fast [--margin 0.1] [--horizon 25]

For every replicate ``RUNS/ENV/rR`` with ``box-sweep/moff/eval-low.json`` and ``box-sweep/mMARGIN/eval-low.json``
(the flow worlds fitted on the low split, scored on the medium episodes), the H-step open-loop error of MOOD-CRL
and MOOD-RL without and with the box (mean, median over the starts, diverged share), beside the best of the
MLP, MLP-next and MOPO worlds in the same replicate's ``eval-low`` run of ``ARCHIVE`` (the workflow's archived
``eval-low_run/result.json``; those runs predate the diverged share). Per env, the means over its replicates and
the goals: the boxed mean at most 0.8x the best baseline's, its median at most 1.1x the unboxed one's on every
replicate, and no diverged start. Where ``box-sweep/mlp/eval-low.json`` exists (``scripts/state_box_baseline.sh``:
the MLP refitted on the replicate's own data, which on another kind of CPU differs from the archived run's), the
tables also hold the boxed flows against it, with the MLP's diverged share.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

FLOWS = ("MOOD-CRL", "MOOD-RL")
BASELINES = ("MLP", "MLP-next", "MOPO")


def _rows(path: Path, horizon: int) -> dict[str, dict]:
    rows = json.loads(path.read_text())["rows"]
    return {r["world"]: r for r in rows
            if r["split"] == "other" and r["measure"] == "open_loop" and r["horizon"] == horizon}


def replicate(runs: Path, archive: Path, env: str, rep: str, margin: str, horizon: int) -> dict | None:
    """One replicate's rows: {world: (off, boxed)} for the flows and {baseline: archived row}; None if missing."""
    sweep = runs / env / rep / "box-sweep"
    off, box = sweep / "moff" / "eval-low.json", sweep / f"m{margin}" / "eval-low.json"
    base = archive / env / rep / "eval-low_run" / "result.json"
    if not (off.exists() and box.exists() and base.exists()):
        return None
    o, b, a = _rows(off, horizon), _rows(box, horizon), _rows(base, horizon)
    here = sweep / "mlp" / "eval-low.json"
    return {"flows": {w: (o[w], b[w]) for w in FLOWS}, "baselines": {w: a[w] for w in BASELINES if w in a},
            "mlp_here": _rows(here, horizon)["MLP"] if here.exists() else None}


def _here(g: dict) -> str:
    m = g["mlp_here"]
    return "-" if m is None else f"{m['s_mae']:.4g} ({m['s_median']:.3g}, {m['diverged']:.1%})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path)
    ap.add_argument("archive", type=Path)
    ap.add_argument("--margin", default="0.1")
    ap.add_argument("--horizon", type=int, default=25)
    args = ap.parse_args(argv)
    found: dict[str, dict[str, dict]] = {}
    for env_dir in sorted(p for p in args.runs.iterdir() if p.is_dir()):
        for rep_dir in sorted(env_dir.glob("r*")):
            got = replicate(args.runs, args.archive, env_dir.name, rep_dir.name, args.margin, args.horizon)
            if got is not None:
                found.setdefault(env_dir.name, {})[rep_dir.name] = got
    if not found:
        print(f"error: no replicate under {args.runs} has box-sweep/moff and box-sweep/m{args.margin} with an "
              f"archived eval-low run under {args.archive}: run scripts/state_box_confirm.sh", file=sys.stderr)
        return 2
    h = args.horizon
    print(f"H = {h}, the worlds fitted on low scored on the medium episodes; margin {args.margin}\n")
    print("| env | replicate | MOOD-CRL mean: off -> box (median, diverged) | MOOD-RL mean: off -> box (median, "
          "diverged) | best archived baseline mean | MLP refitted on this data (median, diverged) |\n"
          "|---|---|---|---|---|---|")
    for env, reps in found.items():
        for rep, got in reps.items():
            cells = []
            for w in FLOWS:
                o, b = got["flows"][w]
                cells.append(f"{o['s_mae']:.4g} -> **{b['s_mae']:.4g}** ({b['s_median']:.3g}, {b['diverged']:.1%})")
            best = min(got["baselines"].items(), key=lambda kv: kv[1]["s_mae"])
            print(f"| {env} | {rep} | {cells[0]} | {cells[1]} | {best[0]} {best[1]['s_mae']:.4g} | {_here(got)} |")
    print("\n| env | replicates | world | mean over replicates: off -> box | best archived baseline (mean over "
          "replicates) | box / baseline | worst median box / off | diverged (largest) | goals met | box / MLP "
          "refitted (its largest diverged) |\n|---|---|---|---|---|---|---|---|---|---|")
    for env, reps in found.items():
        base = {w: statistics.mean(g["baselines"][w]["s_mae"] for g in reps.values()) for w in BASELINES
                if all(w in g["baselines"] for g in reps.values())}
        best = min(base.items(), key=lambda kv: kv[1])
        mine = [g["mlp_here"] for g in reps.values()]
        here = statistics.mean(m["s_mae"] for m in mine) if all(mine) else None
        for w in FLOWS:
            off = statistics.mean(g["flows"][w][0]["s_mae"] for g in reps.values())
            box = statistics.mean(g["flows"][w][1]["s_mae"] for g in reps.values())
            med = max(g["flows"][w][1]["s_median"] / g["flows"][w][0]["s_median"] for g in reps.values())
            div = max(g["flows"][w][1]["diverged"] for g in reps.values())
            ratio = box / best[1]
            met = (ratio <= 0.8) + (med <= 1.1) + (div == 0)
            vs = "-" if here is None else f"{box / here:.2f}x ({max(m['diverged'] for m in mine):.1%})"
            print(f"| {env} | {len(reps)} | {w} | {off:.4g} -> **{box:.4g}** | {best[0]} {best[1]:.4g} | "
                  f"{ratio:.2f}x | {med:.3f} | {div:.1%} | {met} of 3 | {vs} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
