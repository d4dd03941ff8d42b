"""``mood report``: results tables and learning curves from train-policy run folders.

Runs are grouped by their method label (``config.yaml``'s ``method``: Online, MOOD-CRL,
...). A run's score is its final score, the mean real return of its last 3 evaluations
(``result.json``'s ``final_return``; a run folder written before it was recorded, or one still
running, counts its last evaluation); for each method it is averaged over seeds (mean and
standard error); the curve plots mean real return against training episodes with a
standard-error band, plus the data set's top-10% line and a random-policy row.

``--grid`` reads an experiment folder of the workflow (``ROOT/<Env>/r<R>/...``: replicate R has its
own data set, splits, models and policy seed). Each cell's mean and standard error are over its
replicates (a replicate's runs averaged first), so the spread covers independent data sets, models
and policy seeds; in a folder without replicate levels (``ROOT/<Env>/<setting>/...``, one data set
per env) they are over the policy seeds alone, and the table says which.
"""

from __future__ import annotations

import csv
import io
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from mood_cli.core.artifacts import atomic_write, write_csv
from mood_cli.core.errors import MoodError
from mood_cli.core.stats import FINAL_EVALS, mean_se
from mood_cli.paper import COLORS, METHODS, OFFLINE_METHODS, PAPER, PAPER_ENVS, PAPER_METHODS, SETTINGS
from mood_cli.stages.configs import ReportConfig

__all__ = [
    "ReportConfig", "ReportResult", "finished", "read_run", "run_report", "run_grid_report", "read_json_object",
    "run_any_report", "run_scores", "replicate_of", "score_sentence",
]

REPLICATE = re.compile(r"r(\d+)")  # a replicate's folder under its env: ROOT/<Env>/r<R>/

@dataclass
class ReportResult:
    table_markdown: str
    table_path: Path
    csv_path: Path
    plot_path: Path
    rows: list[dict]
    runs_path: Path | None = None  # the grid report's one row per counted run (runs.csv)


def finished(folder: str | Path) -> bool:
    """A run folder whose stage completed (``result.json``): its last metrics row is its final return."""
    return (Path(folder) / "result.json").is_file()


def read_run(folder: str | Path) -> dict:
    """A run folder's config, its real-return curve [(episodes, return)], its final score (``final``), last
    evaluation (``last``) and whether its summary recorded the final score (``scored``) (:func:`run_scores`)."""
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
    final, last, scored = run_scores(folder, curve)
    return {"folder": str(folder), "method": cfg.get("method", "?"), "algo": cfg.get("algo", "?"),
            "env": cfg.get("env_id", "?"), "seed": cfg.get("seed"), "curve": curve, "final": final, "last": last,
            "scored": scored, "eval_episodes": cfg.get("eval_episodes")}


def run_scores(folder: Path, curve: list[tuple[int, float]]) -> tuple[float, float, bool]:
    """A run's final score, its last evaluation, and whether the first is recorded: ``result.json``'s
    ``final_return`` and ``last_return`` (train-policy records both), or the curve's last point for either
    where the run has none of it (still running, or finished under a mood that recorded only the last
    evaluation)."""
    res = _result(folder) if finished(folder) else {}
    last = curve[-1][1]

    def number(key: str) -> float | None:
        value = res.get(key)
        return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None
    final, recorded_last = number("final_return"), number("last_return")
    return (last if final is None else final), (last if recorded_last is None else recorded_last), final is not None


def score_sentence(runs: list[dict]) -> str:
    """What a table's return is: the final score of :func:`run_scores`, saying so for the runs that recorded
    only their last evaluation."""
    evals = sorted({int(r["eval_episodes"]) for r in runs if isinstance(r.get("eval_episodes"), int)})
    of = f" of {' / '.join(map(str, evals))} seeded real-env episodes" if evals else ""
    older = sum(not r["scored"] for r in runs)
    if runs and older == len(runs):
        return (f"Final real return: each run's last evaluation{of} (these runs recorded only that, not the mean "
                f"of the last {FINAL_EVALS}).")
    tail = f", or its last evaluation for the {older} runs that recorded only that" if older else ""
    return f"Final real return: each run's mean over its last {FINAL_EVALS} evaluations{of}{tail}."


def replicate_of(relative: Path) -> int | None:
    """The replicate a run folder belongs to: the R of its first ``rR`` folder below the root (None in a
    layout without replicates)."""
    for part in relative.parts[:-1]:
        hit = REPLICATE.fullmatch(part)
        if hit:
            return int(hit[1])
    return None


def run_any_report(cfg: ReportConfig) -> ReportResult:
    """``mood report``: :func:`run_grid_report` of ``cfg.grid``, or :func:`run_report` of ``cfg.runs``."""
    if cfg.grid is None:
        return run_report(cfg)
    if cfg.runs or cfg.data is not None or cfg.random_episodes != ReportConfig.random_episodes:
        raise MoodError("--grid reads an experiment folder's runs, data and splits itself: drop RUNS, --data and "
                        "--random-episodes, or drop --grid")
    return run_grid_report(cfg.grid, cfg.output)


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
        from mood_cli.envs.real import resolve_env
        from mood_cli.stages.evaluate import EvaluateConfig, run_evaluate

        # the runs' config.yaml names the env: a file, so its module is imported only if named (--env-module)
        resolve_env(env_id, None, cfg.env_module, f"the run folder {cfg.runs[0]}")
        ev = run_evaluate(EvaluateConfig(env=env_id, episodes=cfg.random_episodes, random=True)).eval
        rows.append({"method": "Random policy", "return": ev.mean, "se": ev.se, "last_return": ev.mean,
                     "last_se": ev.se, "seeds": 1, "episodes": cfg.random_episodes})
    top = None
    if cfg.data:
        from mood_cli.data.datasets import load_dataset
        top = load_dataset(cfg.data).top_return(0.1)
        rows.append({"method": "Best 10% of data", "return": top, "se": 0.0, "last_return": top, "last_se": 0.0,
                     "seeds": "-", "episodes": "-"})
    groups: dict[str, list[dict]] = {}
    for r in runs:
        groups.setdefault(f"{r['method']} ({r['algo']})", []).append(r)
    for label, rs in groups.items():
        m, se = mean_se([r["final"] for r in rs])
        last, last_se = mean_se([r["last"] for r in rs])
        rows.append({"method": label, "return": m, "se": se, "last_return": last, "last_se": last_se,
                     "seeds": len(rs), "episodes": rs[0]["curve"][-1][0]})
    md = io.StringIO()
    md.write(score_sentence([r for r in runs if finished(r["folder"])]) + " Mean and standard error over the "
             "runs (seeds).\n\n")
    md.write(f"| {env_id} | final real return | +- s.e. | seeds | training episodes |\n|---|---|---|---|---|\n")
    for r in rows:
        md.write(f"| {r['method']} | {r['return']:z.1f} | {r['se']:z.1f} | {r['seeds']} | {r['episodes']} |\n")
    unfinished = [r["folder"] for r in runs if not finished(r["folder"])]
    if unfinished:
        md.write(f"\nUnfinished, their latest point is shown, not a final return ({len(unfinished)}): "
                 + ", ".join(unfinished) + "\n")
    out = Path(cfg.output)
    out.mkdir(parents=True, exist_ok=True)
    table_path, csv_path, plot_path = out / "results.md", out / "results.csv", out / "learning_curve.png"
    with atomic_write(table_path) as tmp:
        tmp.write_text(md.getvalue())
    write_csv(csv_path, rows)
    _plot(groups, top, env_id, plot_path, rows[0]["return"] if cfg.random_episodes > 0 else None)
    return ReportResult(md.getvalue(), table_path, csv_path, plot_path, rows)


def _units(runs: list[dict]) -> list[list[dict]]:
    """The runs grouped into the units a spread is taken over: one per replicate (``run["replicate"]``), and
    each run without a replicate on its own."""
    units: dict[tuple[str, int], list[dict]] = {}
    for i, r in enumerate(runs):
        key = ("replicate", r["replicate"]) if r.get("replicate") is not None else ("run", i)
        units.setdefault(key, []).append(r)
    return list(units.values())


def _over_units(runs: list[dict], key: str) -> tuple[float, float, int]:
    """Mean and standard error of the runs' ``key`` over their units (:func:`_units`; a unit's runs averaged
    first) and the number of units."""
    units = _units(runs)
    m, se = mean_se([sum(r[key] for r in u) / len(u) for u in units])
    return m, se, len(units)


def _band(ax: Any, runs: list[dict], label: str, color: str | None) -> None:
    """Mean real return over the runs' units (replicates, else seeds) against episodes, with a standard-error
    band."""
    xs = sorted({x for r in runs for x, _ in r["curve"]})
    curves = []
    for unit in _units(runs):
        points: dict[int, list[float]] = {}
        for r in unit:
            for x, y in r["curve"]:
                points.setdefault(x, []).append(y)
        curves.append({x: sum(ys) / len(ys) for x, ys in points.items()})
    stats = [mean_se([c[x] for c in curves if x in c]) for x in xs]
    m = [a for a, _ in stats]
    (line,) = ax.plot(xs, m, label=label, color=color, lw=1.4)
    ax.fill_between(xs, [a - b for a, b in stats], [a + b for a, b in stats], color=line.get_color(), alpha=0.18)


def _plot(groups: dict[str, list[dict]], top: float | None, env_id: str, path: Path,
          random_return: float | None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=120)
    for label, rs in groups.items():
        _band(ax, rs, f"{label}, {len(rs)} seed(s)", None)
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


def _columns(cfg: dict) -> list[str]:
    """The settings a run belongs to: Online serves every column of its algorithm, OptiDICE (and IQL, TD3+BC,
    CQL) every column of its data quality (neither depends on the other axis)."""
    method, algo, setting = cfg.get("method"), cfg.get("algo"), str(cfg.get("setting") or "")
    if method == "Online":
        return [s for s in SETTINGS if s.startswith(f"{algo}-")]
    if method in OFFLINE_METHODS:
        return [s for s in SETTINGS if s.endswith("-" + setting.rsplit("-", 1)[-1])]
    return [setting] if setting in SETTINGS else []


def run_grid_report(root: str, output: str) -> ReportResult:
    """The paper's figure (rows envs, columns settings, one colour per method) and table from an
    experiment folder of the workflow or ``examples/Makefile`` (``ROOT/<Env>/r<R>/...``, or ``ROOT/<Env>/...``
    without replicates; runs tagged ``--setting``)."""
    root_path = Path(root)
    if not root_path.is_dir():
        raise MoodError(f"experiment folder {root} does not exist: run examples/Makefile first")
    cells, budgets, unfinished, per_run = _grid_cells(root_path)
    if not cells and unfinished:
        raise MoodError(f"none of the {len(unfinished)} train-policy runs under {root} has finished (no result.json): "
                        "let them finish, or rerun examples/Makefile, which resumes them")
    if not cells:
        raise MoodError(f"no train-policy runs tagged with --setting under {root}: run examples/Makefile")
    envs = sorted({k[0] for k in cells}, key=lambda e: [*PAPER_ENVS, e].index(e))
    tops = _grid_tops(root_path, envs)
    score, spread, units = _spread_caption(cells)
    md = io.StringIO()
    md.write(f"{score} {spread} In brackets: the number of {units} per cell.\n\n")
    rows = _grid_table(cells, envs, tops, md)
    md.write("\nTraining episodes at the final point: "
             + ", ".join(f"{algo} {' / '.join(map(str, sorted(n)))}" for algo, n in sorted(budgets.items())) + "\n")
    if unfinished:
        md.write(f"\nNot counted, unfinished ({len(unfinished)}): " + ", ".join(unfinished) + "\n")
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    table_path, csv_path, plot_path = out / "results.md", out / "results.csv", out / "figure.png"
    runs_path = out / "runs.csv"
    with atomic_write(table_path) as tmp:
        tmp.write_text(md.getvalue())
    write_csv(csv_path, rows)
    per_run.sort(key=lambda r: ([*PAPER_ENVS, r["env"]].index(r["env"]), r["setting"], r["method"],
                                -1 if r["replicate"] == "" else r["replicate"], r["seed"]))
    write_csv(runs_path, per_run)
    _grid_figure(cells, tops, envs, plot_path, f"Curves: the mean real return at each evaluation. {spread} "
                 "Bands: +- 1 standard error.")
    return ReportResult(md.getvalue(), table_path, csv_path, plot_path, rows, runs_path)


def _grid_cells(root_path: Path) -> tuple[dict, dict[str, set[int]], list[str], list[dict]]:
    """The finished runs under ``root_path`` by (env, setting, method) cell, the training episodes at each
    algorithm's final points, the unfinished run folders, and one row per counted run."""
    cells: dict[tuple[str, str, str], list[dict]] = {}
    budgets: dict[str, set[int]] = {}  # algorithm -> training episodes at the counted runs' final points
    unfinished: list[str] = []
    per_run: list[dict] = []
    for cfg_path in sorted(root_path.rglob("config.yaml")):
        cfg = yaml.safe_load(cfg_path.read_text()) or {}
        if "method" not in cfg or not (cfg_path.parent / "metrics.csv").is_file():
            continue
        if not finished(cfg_path.parent):  # still running, or killed: its last point is not final
            unfinished.append(str(cfg_path.parent.relative_to(root_path)))
            continue
        run = read_run(cfg_path.parent)
        relative = cfg_path.parent.relative_to(root_path)
        run["replicate"] = replicate_of(relative / "config.yaml")
        env = str(run["env"]).split("-v")[0]
        budgets.setdefault(str(run["algo"]), set()).add(run["curve"][-1][0])
        columns = _columns(cfg)
        for setting in columns:
            cells.setdefault((env, setting, run["method"]), []).append(run)
        if columns:
            per_run.append({"env": env, "setting": cfg["setting"], "method": run["method"],
                            "replicate": "" if run["replicate"] is None else run["replicate"], "seed": run["seed"],
                            "return": run["final"], "last_return": run["last"], "episodes": run["curve"][-1][0],
                            "wall_s": _result(cfg_path.parent).get("wall_s", ""), "folder": relative.as_posix()})
    return cells, budgets, unfinished, per_run


def _grid_tops(root_path: Path, envs: list[str]) -> dict[tuple[str, str], float]:
    """The top-10% return of each env's low and medium split, the mean over its replicates' splits
    (``ENV/rR/{low,medium}.h5``) or of the env's own (``ENV/{low,medium}.h5``, a layout without replicates):
    from the data set, or from an archive's ``splits.json`` beside it when the data is not there."""
    tops = {}
    for env in envs:
        folders = [root_path / env, *sorted(p for p in (root_path / env).glob("r*")
                                            if p.is_dir() and REPLICATE.fullmatch(p.name))]
        found = [_split_tops(folder) for folder in folders]
        for q in ("low", "medium"):
            values = [f[q] for f in found if q in f]
            if values:
                tops[(env, q)] = sum(values) / len(values)
    return tops


def _split_tops(folder: Path) -> dict[str, float]:
    """The top-10% returns of ``folder``'s low and medium splits, from the data sets or ``splits.json``."""
    archived = folder / "splits.json"  # an archive of the logs (scripts/archive_runs.py) keeps no data
    missing = not all((folder / f"{q}.h5").is_file() for q in ("low", "medium"))
    kept = read_json_object(archived) if missing and archived.is_file() else {}
    tops = {}
    for q in ("low", "medium"):
        path, entry = folder / f"{q}.h5", kept.get(q)
        if path.is_file():
            from mood_cli.data.datasets import load_dataset
            tops[q] = load_dataset(path).top_return(0.1)
        elif isinstance(entry, dict) and isinstance(entry.get("top10_return"), (int, float)):
            tops[q] = float(entry["top10_return"])
    return tops


def _spread_caption(cells: dict) -> tuple[str, str, str]:
    """What the grid's numbers are: the final score, the units its mean and standard error are over (which
    variance the spread covers), and those units' name."""
    runs = {id(r): r for rs in cells.values() for r in rs}.values()
    replicated = [r for r in runs if r["replicate"] is not None]
    score = score_sentence(list(runs))
    if replicated and len(replicated) == len(runs):
        return score, ("Mean and standard error over replicates, each with its own data set, splits, models and "
                       "policy seed: the spread covers the data's, the model fits' and the policy's variance."), \
            "replicates"
    if replicated:
        return score, ("Mean and standard error over replicates (each with its own data set, models and policy "
                       "seed) and, for the runs outside a replicate folder, over their policy seeds."), \
            "replicates and seeds"
    return score, ("Mean and standard error over policy seeds, on one data set and one set of models per env: "
                   "the spread covers the policy training's variance only."), "seeds"


def _grid_table(cells: dict, envs: list[str], tops: dict, md: io.StringIO) -> list[dict]:
    """One row per (env, setting, method) cell; the Markdown table beside the paper's numbers goes to ``md``."""
    rows = []
    md.write("| env | setting | " + " | ".join(METHODS) + " | top 10% of data |\n")
    md.write("|---|---|" + "---|" * (len(METHODS) + 1) + "\n")
    for env in envs:
        for setting in SETTINGS:
            paper = PAPER.get((env, setting))
            line = [env, setting]
            for i, method in enumerate(METHODS):
                published = paper[i] if paper and i < len(PAPER_METHODS) else ""  # the paper ran its own six
                rs = cells.get((env, setting, method), [])
                if rs:
                    m, se, n = _over_units(rs, "final")
                    last, last_se, _ = _over_units(rs, "last")
                    replicates = len({r["replicate"] for r in rs if r["replicate"] is not None})
                    rows.append({"env": env, "setting": setting, "method": method, "return": m, "se": se,
                                 "last_return": last, "last_se": last_se, "replicates": replicates,
                                 "seeds": len(rs), "episodes": rs[0]["curve"][-1][0],
                                 "paper": published})
                    cell = f"{m:z.0f} +- {se:z.0f} ({n})"
                else:
                    cell = "-"
                line.append(cell + (f" [paper {published}]" if published != "" else ""))
            top = tops.get((env, setting.split("-")[1]))
            line.append(("-" if top is None else f"{top:z.0f}") + (f" [paper {paper[-1]}]" if paper else ""))
            md.write("| " + " | ".join(line) + " |\n")
    return rows


def _result(folder: Path) -> dict:
    return read_json_object(folder / "result.json", "delete it and rerun that stage with --resume")


def read_json_object(path: Path, fix: str = "archive the experiment again with scripts/archive_runs.py") -> dict:
    """A JSON object from ``path`` ({} for another JSON value); invalid JSON is an error naming ``fix``."""
    try:
        res = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as e:
        raise MoodError(f"{path} is not valid JSON ({e}): {fix}") from None
    return res if isinstance(res, dict) else {}


def _short_of(cells: dict, env: str, setting: str, full: int) -> str:
    """A second title line for a panel whose methods' spreads cover fewer units than the fullest cell's (a
    cell still being run, a failed run): ``"2 of 3 runs, Online 3"``, or each short method's count."""
    counts = {m: len(_units(rs)) for m in METHODS if (rs := cells.get((env, setting, m)))}
    short = {m: n for m, n in counts.items() if n < full}
    if not short:
        return ""
    whole = [m for m, n in counts.items() if n == full]
    if len(set(short.values())) == 1 and len(whole) < len(short):
        return f"\n{next(iter(short.values()))} of {full} runs" + "".join(f", {m} {full}" for m in whole)
    return "\n" + ", ".join(f"{m} {n}" for m, n in short.items()) + f" of {full} runs"


def _grid_figure(cells: dict, tops: dict, envs: list[str], path: Path, caption: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(envs), len(SETTINGS), figsize=(13, 3.2 * len(envs)), dpi=110, squeeze=False)
    full = max((len(_units(rs)) for rs in cells.values() if rs), default=0)
    for i, env in enumerate(envs):
        for j, setting in enumerate(SETTINGS):
            ax = axes[i][j]
            for method in METHODS:
                rs = cells.get((env, setting, method))
                if rs:
                    _band(ax, rs, method, COLORS[method])
            top = tops.get((env, setting.split("-")[1]))
            if top is not None:
                ax.axhline(top, color="k", lw=2, ls="--", label="top 10% of data")
            ax.set_title(f"{env}: {setting.replace('-', ' (')} data){_short_of(cells, env, setting, full)}", fontsize=9)
            ax.grid(alpha=0.3)
            if i == len(envs) - 1:
                ax.set_xlabel("policy-training episodes")
            if j == 0:
                ax.set_ylabel("average real return")
    handles, labels = [], []
    for ax in axes.flat:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    height = 3.2 * len(envs)
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=9)
    import textwrap

    fig.text(0.5, 0.004, textwrap.fill(caption, 190), ha="center", va="bottom", fontsize=7.5)
    fig.tight_layout(rect=(0, 0.5 / height, 1, 1 - 0.45 / height))
    with atomic_write(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
