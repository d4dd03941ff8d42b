"""What a grid of runs cost: single-thread hours per env and stage, measured from the run folders.

The env is a run folder's first level under the root, so a workflow's replicates (``ENV/rR/...``) add up
under their env.
Each finished stage's run folder holds ``config.yaml`` (its budget) and ``result.json`` (its
``wall_s``); unfinished ones have no ``result.json`` and are left out. A run resumed with an older
mood restarted its clock; its segments are added up (see :func:`wall_s`). ``--scale-to paper`` also
gives each stage's time at another preset's budgets (read from ``workflow/config.yaml``): time is taken
as linear in epochs for the model fits and in episodes for the policy runs, a lower bound for the
policies, whose episodes lengthen as they improve.

    python scripts/grid_cost.py runs/fast --scale-to paper
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
from collections import defaultdict
from pathlib import Path

import yaml

CONFIG = Path(__file__).resolve().parent.parent / "workflow" / "config.yaml"
# stage -> the preset key holding its budget (epochs or episodes); collect is not scaled
BUDGET_KEYS = {"flow": "flow_epochs", "mapper": "mapper_epochs", "mlp": "mapper_epochs", "mlp-next": "mapper_epochs",
               "mopo": "mapper_epochs",
               "reinforce": "reinforce_episodes", "ppo": "ppo_episodes", "online-reinforce": "reinforce_episodes",
               "online-ppo": "ppo_episodes", "optidice": "optidice_episodes",
               "iql": "iql_steps", "td3bc": "td3bc_steps", "cql": "cql_steps"}  # these three: gradient steps


def preset_budgets(preset: str, config: Path = CONFIG) -> dict[str, int]:
    """The whole-number budgets of one of the workflow config's ``presets``."""
    presets = (yaml.safe_load(config.read_text()) or {}).get("presets") or {}
    if preset not in presets:
        raise ValueError(f"{config} has no preset {preset!r}: use one of its presets ({', '.join(presets)})")
    return {k: v for k, v in presets[preset].items() if isinstance(v, int)}


def stage_of(cfg: dict) -> tuple[str, int | None]:
    """(stage, budget) of a run folder's config: the stage name and its epochs or episodes (None: not scaled)."""
    if "exhaustive" in cfg:
        return "collect", None
    if "horizons" in cfg and "worlds" in cfg:
        return "eval-model", None
    if "transforms" in cfg:
        return "flow", cfg["epochs"]
    if cfg.get("kind") in ("flow", "mlp", "mopo"):
        kind = "mlp-next" if cfg["kind"] == "mlp" and cfg.get("target") == "next" else cfg["kind"]
        return ("mapper" if kind == "flow" else kind), cfg["epochs"]
    if "algo" in cfg:
        algo = cfg["algo"]
        if cfg.get("steps"):  # an offline agent budgeted in gradient steps (train-policy --steps)
            return algo, cfg["steps"]
        return (algo if algo == "optidice" or not cfg.get("env") else f"online-{algo}"), cfg["episodes"]
    raise ValueError("not a collect, fit-flow, fit-mapper, eval-model or train-policy run")


RESUMED = re.compile(r"^\[\s*([\d.]+)s\] resumed after (?:epoch (\d+)|(\d+) episodes)$")


def wall_s(run: Path) -> float:
    """The run's time: ``result.json``'s ``wall_s`` plus any segment an older resume left out.

    ``log.txt`` has a ``resumed after N`` line per resume. Before mood continued the clock, that
    line's time was near 0 and the segment before it ended at the last ``metrics.csv`` row at or
    below N, whose ``wall_s`` is then added.
    """
    total = float(json.loads((run / "result.json").read_text())["wall_s"])
    log, metrics = run / "log.txt", run / "metrics.csv"
    resumes = [m for m in map(RESUMED.match, log.read_text().splitlines()) if m] if log.is_file() else []
    if not resumes or not metrics.is_file():  # most runs: read no metrics
        return total
    with open(metrics, newline="") as f:
        rows = [(float(r.get("epoch") or r.get("episodes")), float(r["wall_s"])) for r in csv.DictReader(f)]
    for hit in resumes:
        at, done = float(hit.group(1)), float(hit.group(2) or hit.group(3))
        before = [w for progress, w in rows if progress <= done]
        if before and at < before[-1]:  # a restarted clock
            total += before[-1]
    return total


def cost(root: str) -> dict[str, dict[str, list[tuple[float, int | None]]]]:
    """env -> stage -> [(seconds, budget)] of every finished stage under ``root/ENV/``."""
    base = Path(root)
    if not base.is_dir():
        raise ValueError(f"{root} is not a folder: pass a grid folder such as runs/fast (workflow/config.yaml's root)")
    out: dict[str, dict[str, list[tuple[float, int | None]]]] = defaultdict(lambda: defaultdict(list))
    for result in sorted(base.glob("*/**/result.json")):
        run = result.parent
        cfg_path = run / "config.yaml"
        if not cfg_path.is_file():
            continue
        try:
            stage, budget = stage_of(yaml.safe_load(cfg_path.read_text()) or {})
            seconds = wall_s(run)
        except yaml.YAMLError:
            raise ValueError(f"{cfg_path} is not YAML: remove {run} or rerun its stage") from None
        except (ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{run} is not a finished mood run ({exc}): remove it or rerun its stage") from None
        out[result.relative_to(base).parts[0]][stage].append((seconds, budget))
    if not out:
        raise ValueError(f"{root} holds no finished runs: run workflow/Snakefile with --config root={root} first")
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("root", help="grid folder (the workflow's root), e.g. runs/fast")
    parser.add_argument("--scale-to", metavar="PRESET", help="also give the time at this preset's budgets")
    args = parser.parse_args(argv)
    try:
        target = preset_budgets(args.scale_to) if args.scale_to else None
        table = cost(args.root)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None
    head = "| env | stage | runs | single-thread h |" + (f" at {args.scale_to} budgets, h |" if target else "")
    print(head)
    print("|---" * (head.count("|") - 1) + "|")

    def row(env: str, stage: str, runs: int, measured: float, scaled: float, bold: str = "") -> str:
        cells = f"| {env} | {stage} | {runs} | {bold}{measured / 3600:.2f}{bold} |"
        return cells + (f" {bold}{scaled / 3600:.1f}{bold} |" if target else "")

    for env, stages in table.items():
        total = [0, 0.0, 0.0]  # runs, measured s, scaled s
        for stage, runs in sorted(stages.items()):
            measured = sum(s for s, _ in runs)
            scaled = sum(s * target[BUDGET_KEYS[stage]] / b if b else s for s, b in runs) if target else 0.0
            print(row(env, stage, len(runs), measured, scaled))
            total = [total[0] + len(runs), total[1] + measured, total[2] + scaled]
        print(row(env, "**all**", total[0], total[1], total[2], bold="**"))


if __name__ == "__main__":
    main()
