"""``mood report``: results tables and learning curves from train-policy run folders.

Runs are grouped by their method label (``config.yaml``'s ``method``: Online, MOOD-CRL,
...). For each method the final real-env return is averaged over seeds (mean and
standard error); the curve plots mean real return against training episodes with a
standard-error band, plus the data set's top-10% line and a random-policy row.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import yaml

from .artifacts import atomic_write
from .errors import MoodError

__all__ = ["ReportConfig", "ReportResult", "run_report", "read_run", "mean_se"]


@dataclass
class ReportConfig:
    runs: list[str]
    output: str
    data: str | None = None
    random_episodes: int = 20


@dataclass
class ReportResult:
    table_markdown: str
    table_path: Path
    csv_path: Path
    plot_path: Path
    rows: list[dict]


def mean_se(xs: list[float]) -> tuple[float, float]:
    m = sum(xs) / len(xs)
    if len(xs) < 2:
        return m, 0.0
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1) / len(xs))


def read_run(folder: str | Path) -> dict:
    """A run folder's config and its real-return curve [(episodes, return)]."""
    folder = Path(folder)
    cfg_path, met_path = folder / "config.yaml", folder / "metrics.csv"
    if not cfg_path.is_file() or not met_path.is_file():
        raise MoodError(f"{folder} is not a train-policy run folder (no config.yaml / metrics.csv): pass the "
                        "folder next to the policy checkpoint, e.g. runs/ip/policy/")
    cfg = yaml.safe_load(cfg_path.read_text()) or {}
    with open(met_path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or "real_return" not in rows[0]:
        raise MoodError(f"{met_path} has no real_return column: it is not a train-policy run")
    curve = [(int(r["episodes"]), float(r["real_return"])) for r in rows]
    return {"folder": str(folder), "method": cfg.get("method", "?"), "algo": cfg.get("algo", "?"),
            "env": cfg.get("env_id", "?"), "seed": cfg.get("seed"), "curve": curve}


def run_report(cfg: ReportConfig) -> ReportResult:
    if not cfg.runs:
        raise MoodError("give at least one run folder")
    runs = [read_run(r) for r in cfg.runs]
    envs = sorted({r["env"] for r in runs})
    if len(envs) != 1:
        raise MoodError(f"runs come from several envs ({', '.join(envs)}): report one env at a time")
    env_id = envs[0]
    rows: list[dict] = []
    if cfg.random_episodes > 0:
        from .stages.evaluate import EvaluateConfig, run_evaluate
        _, ev = run_evaluate(EvaluateConfig(env=env_id, episodes=cfg.random_episodes, random=True))
        rows.append({"method": "Random policy", "return": ev.mean, "se": ev.se, "seeds": 1,
                     "episodes": cfg.random_episodes})
    top = None
    if cfg.data:
        from .datasets import load_dataset
        top = load_dataset(cfg.data).top_return(0.1)
        rows.append({"method": "Best 10% of data", "return": top, "se": 0.0, "seeds": "-", "episodes": "-"})
    groups: dict[str, list[dict]] = {}
    for r in runs:
        groups.setdefault(f"{r['method']} ({r['algo']})", []).append(r)
    for label, rs in groups.items():
        m, se = mean_se([r["curve"][-1][1] for r in rs])
        rows.append({"method": label, "return": m, "se": se, "seeds": len(rs), "episodes": rs[0]["curve"][-1][0]})
    md = io.StringIO()
    md.write(f"| {env_id} | final real return | +- s.e. | seeds | training episodes |\n|---|---|---|---|---|\n")
    for r in rows:
        md.write(f"| {r['method']} | {r['return']:.1f} | {r['se']:.1f} | {r['seeds']} | {r['episodes']} |\n")
    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    table_path, csv_path, plot_path = out / "results.md", out / "results.csv", out / "learning_curve.png"
    with atomic_write(table_path) as tmp:
        tmp.write_text(md.getvalue())
    with atomic_write(csv_path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["method", "return", "se", "seeds", "episodes"])
        w.writeheader()
        w.writerows(rows)
    _plot(groups, top, env_id, plot_path, rows[0]["return"] if cfg.random_episodes > 0 else None)
    return ReportResult(md.getvalue(), table_path, csv_path, plot_path, rows)


def _plot(groups: dict[str, list[dict]], top: float | None, env_id: str, path: Path,
          random_return: float | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=120)
    for label, rs in groups.items():
        xs = sorted({x for r in rs for x, _ in r["curve"]})
        stats = [mean_se([dict(r["curve"])[x] for r in rs if x in dict(r["curve"])]) for x in xs]
        m = [s[0] for s in stats]
        se = [s[1] for s in stats]
        (line,) = ax.plot(xs, m, label=f"{label}, {len(rs)} seed(s)")
        ax.fill_between(xs, [a - b for a, b in zip(m, se, strict=True)],
                        [a + b for a, b in zip(m, se, strict=True)], color=line.get_color(), alpha=0.2)
    if top is not None:
        ax.axhline(top, color="k", lw=1.5, label="top 10% of data")
    if random_return is not None:
        ax.axhline(random_return, color="gray", lw=1, ls="--", label="random policy")
    ax.set_xlabel("policy-training episodes")
    ax.set_ylabel("average return in the real env")
    ax.set_title(env_id)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_write(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
