"""One Markdown row per run of a data-only agent in an archived (or live) fast grid, as docs/results.md lists them.

For every run ``ENV/rR/AGENT-SPLIT/seedR`` under ROOT (a folder with ``result.json`` and ``metrics.csv``, as
``train-policy`` and ``scripts/archive_runs.py`` leave it): the real return at each evaluation, the final score
(the mean of the last 3 evaluations), the final scores of the ``--beside`` agents on the same data set, the
wall time and the agent's ``--stats`` columns of ``metrics.csv`` at the last evaluation.

    python scripts/offline_runs_table.py results/fast-offline --agent cql --stats cql_term q_data_mean alpha
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
from pathlib import Path

from mood_cli.paper import OFFLINE_LABELS

__all__ = ["ENV_ORDER", "fmt", "rows", "table"]

#: the grid's envs in the order of docs/results.md's tables; others follow alphabetically
ENV_ORDER = ("InvertedPendulum", "Hopper", "Walker2d", "HalfCheetah")


def fmt(x: float) -> str:
    """Three significant digits, but whole numbers from 100 up (1000, not 1e+03)."""
    return "nan" if math.isnan(x) else f"{x:.0f}" if abs(x) >= 100 else f"{x:.3g}"


def _run(folder: Path) -> tuple[dict, list[dict[str, str]]]:
    try:
        result = json.loads((folder / "result.json").read_text())
        with open(folder / "metrics.csv", newline="") as f:
            metrics = list(csv.DictReader(f))
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot read the run {folder} ({exc}): archive it again with "
                         "scripts/archive_runs.py") from None
    missing = {"final_return", "wall_s"} - (set(result) if isinstance(result, dict) else set())
    if not missing:  # a finished run's metrics.csv has rows, each with the real return column
        missing = {"real_return"} - set(metrics[0]) if metrics else {"metrics.csv rows"}
    if missing:
        raise ValueError(f"the run {folder} has no {', '.join(sorted(missing))}: it is not a finished "
                         "train-policy run; archive it again with scripts/archive_runs.py")
    return result, metrics


def rows(root: str | Path, agent: str, beside: list[str], stats: list[str]) -> list[list[str]]:
    """The table's cells, one list per run, sorted by env (:data:`ENV_ORDER`), split and replicate."""
    root = Path(root)
    runs = sorted(root.glob(f"*/r*/{agent}-*/seed*/result.json"))
    if not runs:
        raise ValueError(f"no {agent} runs (ENV/rR/{agent}-SPLIT/seedR/result.json) under {root}: pass the grid's "
                         "root or its archive (scripts/archive_runs.py)")

    def key(path: Path) -> tuple:
        env, rep, run = path.parts[-5:-2]
        return (ENV_ORDER.index(env) if env in ENV_ORDER else len(ENV_ORDER), env, run, int(rep[1:]))

    out = []
    for path in sorted(runs, key=key):
        env, rep, run = path.parts[-5:-2]
        split = run.removeprefix(f"{agent}-")
        result, metrics = _run(path.parent)
        curve = ", ".join(fmt(float(m["real_return"])) for m in metrics)
        others = []
        for other in beside:
            found = sorted((path.parents[2] / f"{other}-{split}").glob("seed*/result.json"))
            others.append(fmt(_run(found[0].parent)[0]["final_return"]) if found else "-")
        last = metrics[-1]
        missing = [s for s in stats if s not in last]
        if missing:
            raise ValueError(f"{path.parent}/metrics.csv has no column {', '.join(missing)}: "
                             f"name columns it has ({', '.join(last)})")
        out.append([env, split, rep, curve, f"**{fmt(result['final_return'])}**", " / ".join(others),
                    f"{result['wall_s']:.0f} s", ", ".join(fmt(float(last[s])) for s in stats)])
    return out


def table(root: str | Path, agent: str, beside: list[str], stats: list[str]) -> str:
    """The Markdown table: a header naming the agent, its ``beside`` agents and ``stats``, then :func:`rows`."""
    cells = rows(root, agent, beside, stats)
    beside_names = " / ".join(OFFLINE_LABELS[b] for b in beside)
    head = ["env", "split", "replicate", "real return at each evaluation", f"{OFFLINE_LABELS[agent]} final",
            f"{beside_names} final, same data", "wall", f"{', '.join(stats)} at the end"]
    lines = ["| " + " | ".join(head) + " |", "|---" * len(head) + "|"]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in cells])


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/offline_runs_table.py",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("root", metavar="ROOT", help="the grid's root or its archive, e.g. results/fast-offline")
    parser.add_argument("--agent", default="cql", choices=list(OFFLINE_LABELS), help="the agent's run prefix")
    parser.add_argument("--beside", nargs="*", default=["iql", "td3bc"], choices=list(OFFLINE_LABELS),
                        help="agents whose final scores on the same data set are listed beside")
    parser.add_argument("--stats", nargs="*", default=["cql_term", "q_data_mean", "alpha"],
                        help="metrics.csv columns shown at the last evaluation")
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:
        return int(stop.code or 0)
    try:
        print(table(args.root, args.agent, args.beside, args.stats))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
