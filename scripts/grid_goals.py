"""Which of the grid's per-cell goals MOOD-CRL meets, read from `mood report --grid`'s results.csv.

The goals (docs/results.md): MOOD-CRL's final return at or above the paper's MOOD-CRL, at least 0.9x Online at
the same budget, and above MOPO, MLP, OptiDICE and MOOD-RL, and above the standard offline model-free baselines
IQL, TD3+BC and CQL (each at its own budget of gradient steps). A goal whose method has no run in a cell is "-" (not
assessed) rather than missed. Comparisons are of the cells' means of the runs' final scores
(over replicates, or over policy seeds in a folder without replicates).

    python scripts/grid_goals.py runs/fast/report/results.csv
"""

from __future__ import annotations

import csv
import sys
from collections import Counter

BASELINES = ("MOPO", "MLP", "OptiDICE", "MOOD-RL", "IQL", "TD3+BC", "CQL")
GOALS = ("paper", "0.9x Online", *(f"> {b}" for b in BASELINES))


COLUMNS = {"env", "setting", "method", "return", "paper"}


def goals(path: str) -> list[tuple[str, str, dict[str, bool | None]]]:
    """One (env, setting, {goal: met}) per cell that has MOOD-CRL; ``None`` where the goal's method has no run.

    Raises ValueError, naming the fix, for a file that is missing or is not the report's CSV.
    """
    cells: dict[tuple[str, str], dict[str, dict[str, str]]] = {}
    try:
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            missing = COLUMNS - set(reader.fieldnames or ())
            if missing:
                raise ValueError(f"{path} has no column {', '.join(sorted(missing))}: pass the results.csv that "
                                 "`mood report --grid ROOT -o DIR` writes into DIR")
            for row in reader:
                cells.setdefault((row["env"], row["setting"]), {})[row["method"]] = row
    except OSError as exc:
        raise ValueError(f"cannot read {path} ({exc.strerror}): run `mood report --grid ROOT -o DIR` first "
                         "and pass DIR/results.csv") from None
    out = []
    for (env, setting), m in cells.items():
        if "MOOD-CRL" not in m:
            continue
        crl = float(m["MOOD-CRL"]["return"])
        paper = m["MOOD-CRL"]["paper"]
        met: dict[str, bool | None] = {
            "paper": crl >= float(paper) if paper else None,
            "0.9x Online": crl >= 0.9 * float(m["Online"]["return"]) if "Online" in m else None}
        met.update({f"> {b}": crl > float(m[b]["return"]) if b in m else None for b in BASELINES})
        out.append((env, setting, met))
    return out


def main(path: str) -> None:
    rows = goals(path)
    print("| env | setting | " + " | ".join(GOALS) + " | met |")
    print("|---" * (len(GOALS) + 3) + "|")
    for env, setting, met in rows:
        assessed = [v for v in met.values() if v is not None]
        print(f"| {env} | {setting} | " + " | ".join({True: "yes", False: "no", None: "-"}[met[g]] for g in GOALS)
              + f" | {sum(assessed)} / {len(assessed)} |")
    counts = Counter(g for _, _, met in rows for g in GOALS if met[g])
    of = Counter(g for _, _, met in rows for g in GOALS if met[g] is not None)
    print("\nCells meeting each goal (of the cells that assess it): "
          + ", ".join(f"{g} {counts[g]}/{of[g]}" for g in GOALS if of[g]))


if __name__ == "__main__":
    try:
        main(sys.argv[1] if len(sys.argv) > 1 else "runs/fast/report/results.csv")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
