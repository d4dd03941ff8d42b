"""Counterfactual s' and r against the simulator, for every world kind, on the MuJoCo envs.

    python bench/counterfactuals.py [--envs InvertedPendulum Hopper Walker2d HalfCheetah] [--rows 2000] [--max-rows N]
    python bench/counterfactuals.py --workflow runs/fast [--replicate 0]   # the workflow's worlds, nothing fitted

Per env, at the fast preset's model budgets of examples/Makefile (collect 3000 episodes, the low split
capped at 100,000 transitions; flows 100 epochs, mappers and MLPs 50, MOPO at most 50), the script fits
MOOD-CRL (flow with the env's graph), MOOD-RL (``fit-flow --no-graph``), the MLP (``--target delta`` and
``--target next``) and MOPO, each stage skipped when its file exists. ``--workflow ROOT`` links the data, the low
split and the seven low-split models of the workflow's replicate ``--replicate`` (``ROOT/ENV/rR/``, built by its
``eval_model`` or ``worlds`` target) instead, so the benchmark scores the policy grid's own worlds.
It then asks ``mood counterfactual --truth`` on a seeded sample of ``--rows`` factual rows of the
training data, once with uniform random alternative actions and once with another row's action
(``shuffled``), for MOOD-CRL and MOOD-RL's counterfactual and interventional answers and every baseline's
interventional one, all with the MOOD-CRL world's ``log p(s*, a*)`` as the in-support split. "factual s'"
is the answer that ignores the intervention (``s'* = s'``, ``r* = r``), for scale.

Writes ``ROOT/report/counterfactuals.{md,csv,png}``: the MAE of s' and r in and out of support per env and
answer, the goal check (in support, MOOD-CRL's counterfactual s' error at most half the best interventional
baseline's, MLP and MOPO, on at least 3 of 4 envs), and the figure (s' error by the alternative action's
distance from the factual one, one line per answer). The report covers every env under ROOT that has
results, so envs can be run one at a time. ``--max-rows N`` below 100,000 is a reduced run (the split
capped at N rows, the same epochs), kept in its own files (``low-N.h5``, ``models-N/``, ``queries-N/``)
and labelled with N in the report.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import torch
from common import GRAPHS, ROOT

from mood_cli.stages.counterfactual import CounterfactualConfig, run_counterfactual

MOOD = [sys.executable, "-m", "mood_cli", "--threads", "1"]
SOURCES = ("random", "shuffled")
FLOW_EPOCHS, MAPPER_EPOCHS, MAX_ROWS = 100, 50, 100_000
BINS = np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.45, 1.0])  # action distance: mean |a* - a| / (high - low)
NEAR = 0.1  # the table's split of the distance


def sh(args: list[str], log: Path) -> float:
    """Run one stage (nice 10, one thread), appending its output to ``log``; returns its wall seconds."""
    t = time.time()
    with open(log, "a") as f:
        f.write("$ " + " ".join(args) + "\n")
        f.flush()
        subprocess.run(["nice", "-n", "10", *args], check=True, stdout=f, stderr=subprocess.STDOUT,
                       env={**os.environ, "OMP_NUM_THREADS": "1"}, cwd=ROOT)
    return time.time() - t


#: (label, world file stem, query) of every answer scored.
ANSWERS = (("MOOD-CRL (counterfactual)", "world-crl", "counterfactual"),
           ("MOOD-CRL (interventional)", "world-crl", "interventional"),
           ("MOOD-RL (counterfactual)", "world-rl", "counterfactual"),
           ("MOOD-RL (interventional)", "world-rl", "interventional"),
           ("MLP delta (interventional)", "world-mlp", "interventional"),
           ("MLP next (interventional)", "world-mlp-next", "interventional"),
           ("MOPO (interventional)", "world-mopo", "interventional"))
#: The benchmark's files of one env -> the workflow replicate's (ENV/rR/...) they link to under --workflow.
WORKFLOW_FILES = {"data.h5": "data.h5", "low.h5": "low.h5",
                  **{f"models/{k}.pt": f"models/{k}-low.pt"
                     for k in ("flow-crl", "flow-rl", "world-crl", "world-rl", "world-mlp", "world-mlp-next",
                               "world-mopo")}}


def fail(message: str) -> None:
    """One ``error:`` line on stderr and exit code 2, as the mood CLI does for bad input."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def link_workflow(env: str, root: Path, workflow: Path, replicate: int) -> None:
    """Link a workflow replicate's data, low split and low-split worlds into ``root/env`` (nothing is fitted)."""
    src = workflow / env / f"r{replicate}"
    missing = [str(src / v) for v in WORKFLOW_FILES.values() if not (src / v).exists()]
    if missing:
        fail(f"{missing[0]} does not exist ({len(missing)} files missing): build them with "
             f"`snakemake -s workflow/Snakefile --cores 2 {src}/eval-low.json --config preset=... envs=[{env}] "
             f"replicates=[{replicate}]`, or leave out --workflow to fit the benchmark's own")
    for mine, theirs in WORKFLOW_FILES.items():
        link = root / env / mine
        link.parent.mkdir(parents=True, exist_ok=True)
        if link.is_symlink() or link.exists():
            if link.resolve() == (src / theirs).resolve():
                continue
            fail(f"{link} exists and is not {src / theirs}: remove {root / env} to rerun from --workflow")
        link.symlink_to((src / theirs).resolve())


BASELINES = ("MLP delta (interventional)", "MLP next (interventional)", "MOPO (interventional)")


def tag(max_rows: int) -> str:
    """File-name suffix of a run whose training split is capped below the fast preset's 100,000 rows."""
    return "" if max_rows == MAX_ROWS else f"-{max_rows}"


def fit_env(env: str, root: Path, max_rows: int, rows: int, log: Path, times: dict[str, float]) -> None:
    d, models = root / env, root / env / f"models{tag(max_rows)}"
    low = d / f"low{tag(max_rows)}.h5"
    models.mkdir(parents=True, exist_ok=True)
    steps = [
        (d / "data.h5", ["collect", "--env", f"{env}-v5", "--episodes", "3000", "--seed", "0", "-q"]),
        (low, ["split", str(d / "data.h5"), "--quality", "low", "--max-rows", str(max_rows), "--seed", "0"]),
        (models / "flow-crl.pt", ["fit-flow", str(low), "--graph", f"graphs/{GRAPHS[env + '-v5']}",
                                  "--epochs", str(FLOW_EPOCHS), "-q"]),
        (models / "world-crl.pt", ["fit-mapper", str(low), "--flow", str(models / "flow-crl.pt"),
                                   "--epochs", str(MAPPER_EPOCHS), "-q"]),
        (models / "world-mlp.pt", ["fit-mapper", str(low), "--kind", "mlp", "--epochs", str(MAPPER_EPOCHS), "-q"]),
        (models / "world-mopo.pt", ["fit-mapper", str(low), "--kind", "mopo", "--epochs", str(MAPPER_EPOCHS), "-q"]),
        (models / "world-mlp-next.pt", ["fit-mapper", str(low), "--kind", "mlp", "--target", "next",
                                        "--epochs", str(MAPPER_EPOCHS), "-q"]),
        (models / "flow-rl.pt", ["fit-flow", str(low), "--no-graph", "--epochs", str(FLOW_EPOCHS), "-q"]),
        (models / "world-rl.pt", ["fit-mapper", str(low), "--flow", str(models / "flow-rl.pt"),
                                  "--epochs", str(MAPPER_EPOCHS), "-q"]),
    ]
    for out, args in steps:  # each world's queries right after its fit, so a stopped run has whole answers
        if not out.exists():
            times[f"{env} {out.stem}"] = sh([*MOOD, *args, "-o", str(out)], log)
            print(f"{env}: {out.name} in {times[f'{env} {out.stem}']:.0f} s", flush=True)
        if out.name.startswith("world-"):
            query_env(env, root, max_rows, rows, times)


def query_env(env: str, root: Path, max_rows: int, rows: int, times: dict[str, float]) -> None:
    """Every answer's queries whose world exists and whose output does not."""
    d, t = root / env, tag(max_rows)
    (d / f"queries{t}").mkdir(exist_ok=True)
    for label, stem, query in ANSWERS:
        if not (d / f"models{t}" / f"{stem}.pt").exists():
            continue
        for src in SOURCES:
            out = d / f"queries{t}" / f"{stem}-{query}-{src}.h5"
            if not out.exists():  # in this process: the stage is `mood counterfactual`, without its start-up
                start = time.time()
                run_counterfactual(CounterfactualConfig(
                    world=str(d / f"models{t}" / f"{stem}.pt"), data=str(d / f"low{t}.h5"), output=str(out),
                    query=query, actions=src, rows=rows, truth=True, support=str(d / f"models{t}" / "world-crl.pt"),
                    seed=0))
                times[f"{env} {out.stem}"] = time.time() - start
                print(f"{env}: {label} {src} in {times[f'{env} {out.stem}']:.1f} s", flush=True)


def per_row(path: Path) -> dict[str, np.ndarray]:
    """One answer file's per-row errors (restored rows only), support flags and action distances."""
    with h5py.File(path, "r") as f:
        c = {k: f[k][()] for k in f}
        env = f.attrs["env_id"]
    from mood_cli.envs.real import env_facts

    facts = env_facts(env)
    span = np.asarray(facts["action_high"]) - np.asarray(facts["action_low"])
    ok = c["restored"]
    pred_s, pred_r = c["cf_next_observations"].astype(np.float64), c["cf_rewards"].astype(np.float64)
    good = np.isfinite(pred_s).all(1) & np.isfinite(pred_r) & (np.abs(pred_s) <= 1e6).all(1) & (np.abs(pred_r) <= 1e6)
    pred_s = np.where(good[:, None], pred_s, c["cf_observations"])  # scored as a model rollout treats it
    pred_r = np.where(good, pred_r, 0.0)
    t_s, t_r = c["truth_next_observations"][ok], c["truth_rewards"][ok]
    return {"s_err": np.abs(pred_s[ok] - t_s).mean(1), "r_err": np.abs(pred_r[ok] - t_r),
            "copy_s_err": np.abs(c["next_observations"][ok] - t_s).mean(1),
            "copy_r_err": np.abs(c["rewards"][ok] - t_r),
            "in_support": c["in_support"][ok], "dist": (np.abs(c["do_actions"] - c["actions"]) / span).mean(1)[ok],
            "unusable": ~good[ok], "restored": ok}


def query_folder(root: Path, env: str) -> Path | None:
    """The env's query results: the fast preset's (``queries``), else a reduced run's (``queries-N``)."""
    for q in [root / env / "queries", *sorted((root / env).glob("queries-*"))]:
        if (q / f"world-crl-counterfactual-{SOURCES[-1]}.h5").exists():
            return q
    return None


def report(root: Path) -> None:
    found = {e: query_folder(root, e) for e in ("InvertedPendulum", "Hopper", "Walker2d", "HalfCheetah")}
    folders = {(e if q.name == "queries" else f"{e} ({q.name[8:]} rows)"): q for e, q in found.items() if q}
    envs = list(folders)
    if not envs:
        print("no results yet")
        return
    table, curves, goal = [], {}, {}
    for env in envs:
        pooled: dict[str, dict[str, np.ndarray]] = {}
        for label, stem, q in ANSWERS:
            files = [folders[env] / f"{stem}-{q}-{s}.h5" for s in SOURCES]
            if not all(f.exists() for f in files):
                continue
            parts = [per_row(f) for f in files]
            pooled[label] = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        first = next(iter(pooled.values()))
        pooled = {"factual s' (ignores the intervention)": {**first, "s_err": first["copy_s_err"],
                                                            "r_err": first["copy_r_err"],
                                                            "unusable": np.zeros_like(first["unusable"])},
                  **pooled}
        for label, p in pooled.items():
            ins = p["in_support"]
            row = {"env": env, "answer": label, "rows": len(ins), "in_support_rows": int(ins.sum())}
            for name, mask in (("in", ins), ("out", ~ins)):
                row[f"s_mae_{name}"] = float(p["s_err"][mask].mean()) if mask.any() else float("nan")
                row[f"r_mae_{name}"] = float(p["r_err"][mask].mean()) if mask.any() else float("nan")
            near = p["dist"] < NEAR
            row["s_mae_near"] = float(p["s_err"][near].mean()) if near.any() else float("nan")
            row["s_mae_far"] = float(p["s_err"][~near].mean()) if (~near).any() else float("nan")
            row["unusable"] = int(p["unusable"].sum())
            table.append(row)
            idx = np.digitize(p["dist"], BINS[1:-1])
            curves[(env, label)] = [float(p["s_err"][idx == b].mean()) if (idx == b).sum() >= 20 else float("nan")
                                    for b in range(len(BINS) - 1)]
        rows = {r["answer"]: r for r in table if r["env"] == env}
        base = min(rows[b]["s_mae_in"] for b in BASELINES if b in rows)
        goal[env] = (rows["MOOD-CRL (counterfactual)"]["s_mae_in"], base)
    met = sum(cf <= 0.5 * b for cf, b in goal.values())
    out = root / "report"
    out.mkdir(exist_ok=True)
    md = io.StringIO()
    md.write("| env | answer | rows (in support) | s' MAE in support | r MAE in support | s' MAE out of support "
             f"| r MAE out of support | s' MAE, distance < {NEAR} | s' MAE, distance >= {NEAR} | unusable |\n"
             "|---|---|---|---|---|---|---|---|---|---|\n")
    for r in table:  # "-": no pair in that group (e.g. none out of support)
        cells = " | ".join("-" if np.isnan(r[k]) else f"{r[k]:.4g}" for k in
                           ("s_mae_in", "r_mae_in", "s_mae_out", "r_mae_out", "s_mae_near", "s_mae_far"))
        md.write(f"| {r['env']} | {r['answer']} | {r['rows']} ({r['in_support_rows']}) | {cells} | {r['unusable']} |\n")
    md.write("\nGoal (in support, MOOD-CRL counterfactual s' MAE <= 0.5 x the best interventional baseline):\n\n")
    for env, (cf, b) in goal.items():
        md.write(f"- {env}: {cf:.4g} vs 0.5 x {b:.4g} = {0.5 * b:.4g}: {'met' if cf <= 0.5 * b else 'not met'} "
                 f"(ratio {cf / b:.3f})\n")
    md.write(f"- met on {met} of {len(goal)} envs run (goal: 3 of 4)\n")
    (out / "counterfactuals.md").write_text(md.getvalue())
    with open(out / "counterfactuals.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    figure(envs, curves, [label for label in dict.fromkeys(r["answer"] for r in table)], out / "counterfactuals.png")
    print(md.getvalue())
    print(f"wrote {out}/counterfactuals.md, .csv and .png")


def figure(envs: list[str], curves: dict, labels: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    centers = (BINS[:-1] + BINS[1:]) / 2
    fig, axes = plt.subplots(1, len(envs), figsize=(4.6 * len(envs) + 2.6, 3.8), dpi=110, squeeze=False)
    styles = {"counterfactual": "-", "interventional": "--"}
    for ax, env in zip(axes[0], envs, strict=True):
        for k, label in enumerate(labels):
            ys = curves.get((env, label))
            if ys is None:
                continue
            ls = ":" if label.startswith("factual") else styles["counterfactual" if "counterfactual" in label
                                                                  else "interventional"]
            ax.plot(centers, ys, ls, marker="o", ms=3, color="k" if label.startswith("factual") else f"C{k}",
                    label=label)
        ax.set_yscale("log")
        ax.set_title(env, fontsize=10)
        ax.set_xlabel("mean |a* - a| / action range", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("s' MAE against the simulator", fontsize=9)
    handles, names = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, names, loc="center right", fontsize=8)
    fig.tight_layout(rect=(0, 0, 1 - 2.5 / (4.6 * len(envs) + 2.6), 1))
    fig.savefig(path)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="+", default=["InvertedPendulum", "Hopper", "Walker2d", "HalfCheetah"])
    ap.add_argument("--rows", type=int, default=2000, help="factual rows per query (seeded sample)")
    ap.add_argument("--root", default="runs/counterfactuals")
    ap.add_argument("--max-rows", type=int, default=MAX_ROWS,
                    help="cap of the training split (the fast preset's 100,000; a smaller cap is a reduced run)")
    ap.add_argument("--workflow", help="a workflow root (e.g. runs/fast): link its replicate's data and low-split "
                    "worlds instead of fitting them (the fast preset's budgets, every option of its config)")
    ap.add_argument("--replicate", type=int, default=0, help="the workflow replicate --workflow links (default 0)")
    ap.add_argument("--report-only", action="store_true")
    args = ap.parse_args()
    os.nice(10)
    torch.set_num_threads(1)
    root = ROOT / args.root
    root.mkdir(parents=True, exist_ok=True)
    times: dict[str, float] = {}
    if not args.report_only:
        for env in args.envs:
            log = root / env / "bench.log"
            log.parent.mkdir(parents=True, exist_ok=True)
            if args.workflow:
                link_workflow(env, root, ROOT / args.workflow, args.replicate)
            fit_env(env, root, args.max_rows, args.rows, log, times)
        timing = root / "report" / "times.json"
        timing.parent.mkdir(exist_ok=True)
        old = json.loads(timing.read_text()) if timing.exists() else {}
        timing.write_text(json.dumps({**old, **{k: round(v, 1) for k, v in times.items()}}, indent=1))
    report(root)


if __name__ == "__main__":
    main()
