"""Which of the grid's per-cell goals MOOD-CRL meets, read from `mood report --grid`'s results.csv.

The goals (docs/results.md): MOOD-CRL's final return at or above the paper's MOOD-CRL, at least 0.9x Online at
the same budget, and above MOPO, MLP and OptiDICE. Comparisons are of the cells' means of the runs' final scores
(over replicates, or over policy seeds in a folder without replicates).

    python scripts/grid_goals.py runs/fast/report/results.csv
"""

from __future__ import annotations

import csv
import sys
from collections import Counter

BASELINES = ("MOPO", "MLP", "OptiDICE")
GOALS = ("paper", "0.9x Online", *(f"> {b}" for b in BASELINES))


COLUMNS = {"env", "setting", "method", "return", "paper"}


def goals(path: str) -> list[tuple[str, str, dict[str, bool]]]:
    """One (env, setting, {goal: met}) per cell that has MOOD-CRL, Online and the three baselines.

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
        if not {"MOOD-CRL", "Online", *BASELINES} <= m.keys():
            continue
        crl = float(m["MOOD-CRL"]["return"])
        paper = m["MOOD-CRL"]["paper"]
        met = {"paper": bool(paper) and crl >= float(paper), "0.9x Online": crl >= 0.9 * float(m["Online"]["return"])}
        met.update({f"> {b}": crl > float(m[b]["return"]) for b in BASELINES})
        out.append((env, setting, met))
    return out


def main(path: str) -> None:
    rows = goals(path)
    print("| env | setting | " + " | ".join(GOALS) + " | met |")
    print("|---" * (len(GOALS) + 3) + "|")
    for env, setting, met in rows:
        print(f"| {env} | {setting} | " + " | ".join("yes" if met[g] else "no" for g in GOALS)
              + f" | {sum(met.values())} / {len(GOALS)} |")
    counts = Counter(g for _, _, met in rows for g in GOALS if met[g])
    print(f"\nCells meeting each goal, of {len(rows)}: " + ", ".join(f"{g} {counts[g]}" for g in GOALS))


if __name__ == "__main__":
    try:
        main(sys.argv[1] if len(sys.argv) > 1 else "runs/fast/report/results.csv")
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2)
