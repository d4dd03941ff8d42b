r"""``mood eval-model``: how well world models predict, one step and open loop, on the training split and another.

For each world and each split (``data``: the training split; ``other``: the out-of-distribution one):

- the one-step MAE of ``s'`` and ``r`` over the split's rows (:func:`~mood_cli.stages.fit_mapper.one_step_errors`);
- for each horizon ``H``, the open-loop ``H``-step error: from ``K`` start rows ``t`` drawn (seeded) among
  those followed by ``H - 1`` more consecutive steps of the same episode (``episode_index``, ``step_index``),
  the model replays the data's own actions from the data's state,

  .. math:: \hat s_0 = s_t, \qquad (\hat s_{k+1}, \hat r_k) = f(\hat s_k, a_{t+k}), \quad k = 0..H-1,

  and the error is that of the last step against the data,
  :math:`\mathrm{mean}_i |\hat s_H - s'_{t+H-1}|` and :math:`|\hat r_{H-1} - r_{t+H-1}|` (averaged over the
  state's dimensions and the starts). Point predictions (``predict_mean``): no sampling, no MOPO penalty.
  A non-finite or exploded prediction is replaced as a ``ModelEnv`` does (``s' = s``, ``r = 0``) and counted
  in ``unusable``. Beside that mean, the median and the 90th percentile over the starts of each start's
  error :math:`e_t = \mathrm{mean}_i |\hat s_H - s'_{t+H-1}|_i` (``s_median``, ``s_p90``): a few diverging
  rollouts can carry a mean that says little about the typical one. ``diverged`` is the share of starts whose
  error in some state dimension exceeds ``--diverged`` (default 10) standard deviations of that dimension's
  next state in the training split, :math:`\max_i |\hat s_{H,i} - s'_{t+H-1,i}| / \sigma_i > k`: the rollouts
  that left the data, however few.

Writes ``results.md``, ``results.csv`` (one row per world, split and horizon) and ``results.png`` (error
against H, one line per world, one panel per split) into the output folder, with a run folder beside it.
"""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from mood_cli.core.artifacts import atomic_write, check_output_dir, load_checkpoint, provenance, write_csv
from mood_cli.core.errors import MoodError
from mood_cli.core.fitting import resolve_device
from mood_cli.core.stage import StageRun
from mood_cli.data.datasets import TransitionData, load_dataset
from mood_cli.models.steps import STEP_KINDS, choose_step, point_predictor
from mood_cli.models.worlds import check_world, world_from_checkpoint
from mood_cli.models.worlds.base import WorldModel
from mood_cli.stages.configs import EvalModelConfig, parse_world_spec
from mood_cli.stages.fit_mapper import one_step_errors

__all__ = ["EvalModelConfig", "EvalModelResult", "consecutive_run", "open_loop_errors", "run_eval_model",
           "world_label", "next_state_spread"]


@dataclass
class EvalModelResult:
    output: Path
    rows: list[dict[str, Any]]
    table_markdown: str
    table_path: Path
    csv_path: Path
    plot_path: Path
    notes: list[str]  # what the run left out, and why (horizons no run of the data covers)


def world_label(blob: dict[str, Any]) -> str:
    """A world's kind as the tables name it: MOOD-CRL, MOOD-RL, MLP (delta), MLP-next, MOPO."""
    kind = blob["world_kind"]
    if kind == "flow":
        name = "MOOD-CRL" if blob.get("graph") is not None else "MOOD-RL"
        target = blob["flow_config"].get("target", "next")
        return f"{name} ({target})"
    if kind == "mlp":
        return "MLP-next" if blob["mlp_config"].get("target", "delta") == "next" else "MLP"
    return kind.upper()


def consecutive_run(data: TransitionData) -> np.ndarray:
    """``run[i]``: how many rows from ``i`` on are consecutive steps of one episode (``run[i] >= 1``)."""
    ep, st = np.asarray(data.episode_index), np.asarray(data.step_index)
    nxt = np.zeros(len(ep), dtype=bool)
    nxt[:-1] = (ep[1:] == ep[:-1]) & (st[1:] == st[:-1] + 1)
    run = np.ones(len(ep), dtype=np.int64)
    for i in range(len(ep) - 2, -1, -1):  # one backward sweep; rows are few million at most
        if nxt[i]:
            run[i] = run[i + 1] + 1
    return run


@torch.no_grad()
def open_loop_errors(world: WorldModel, data: TransitionData, horizon: int, starts: int, seed: int,
                     device: torch.device, run: np.ndarray | None = None,
                     predict: Callable[[Tensor, Tensor], tuple[Tensor, Tensor]] | None = None,
                     spread: Tensor | None = None, diverged: float = 10.0) -> dict[str, float]:
    """The open-loop ``horizon``-step error from up to ``starts`` seeded start rows (see the module);
    ``predict(s, a) -> (s', r)`` is the world's point prediction as its step runs (default: eager), ``spread``
    the per-dimension standard deviation a start's error is measured against (default: ``data``'s next
    states), ``diverged`` the multiple of it beyond which a start counts as diverged."""
    run = consecutive_run(data) if run is None else run
    predict = predict or point_predictor(world, choose_step(world, "eager"))
    ok = np.flatnonzero(run >= horizon)
    if len(ok) == 0:
        return {"starts": 0, "s_mae": float("nan"), "r_mae": float("nan"), "unusable": float("nan"),
                "s_median": float("nan"), "s_p90": float("nan"), "diverged": float("nan")}
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(ok, size=min(starts, len(ok)), replace=False))
    s = torch.as_tensor(data.observations[pick], device=device)  # only the start rows go to the device
    unusable = torch.zeros(len(pick), dtype=torch.bool, device=device)
    for k in range(horizon):
        nxt, r = predict(s, torch.as_tensor(data.actions[pick + k], device=device))
        good = world.usable(nxt, r)
        unusable |= ~good
        s = torch.where(good[:, None], nxt, s)
        r = torch.where(good, r, torch.zeros_like(r))
    last = pick + horizon - 1
    s_true = torch.as_tensor(data.next_observations[last], device=device)
    r_true = torch.as_tensor(data.rewards[last], device=device)
    err = (s - s_true).abs()
    per_start = err.mean(1).double().cpu().numpy()
    spread = next_state_spread(data) if spread is None else spread
    off = (err / spread.to(err.device)).amax(1) > diverged
    return {"starts": len(pick), "s_mae": err.mean().item(), "r_mae": (r - r_true).abs().mean().item(),
            "unusable": unusable.float().mean().item(), "s_median": float(np.median(per_start)),
            "s_p90": float(np.quantile(per_start, 0.9)), "diverged": off.float().mean().item()}


def next_state_spread(data: TransitionData) -> Tensor:
    """Per-dimension standard deviation of a split's next states (at least 1e-6: a constant dimension)."""
    return torch.as_tensor(np.asarray(data.next_observations, dtype=np.float64).std(0), dtype=torch.float32
                           ).clamp_min(1e-6)


def _check_options(cfg: EvalModelConfig) -> None:
    """Refuse bad options before anything is read or written."""
    if not cfg.worlds:
        raise MoodError("give at least one world checkpoint (e.g. mood eval-model world.pt --data low.h5 ...)")
    if not cfg.horizons or min(cfg.horizons) < 1 or cfg.starts < 1 or cfg.rows < 1:
        raise MoodError("--horizons, --starts and --rows must be positive integers")
    if cfg.step not in STEP_KINDS:  # a world's own step is resolved per world later
        raise MoodError(f"unknown --step '{cfg.step}': choose one of {', '.join(STEP_KINDS)}")
    if not cfg.diverged > 0:
        raise MoodError(f"--diverged must be a positive multiple of the spread, got {cfg.diverged}")


def run_eval_model(cfg: EvalModelConfig) -> EvalModelResult:
    _check_options(cfg)
    specs = [parse_world_spec(w) for w in cfg.worlds]
    labels = [label for label, _ in specs]
    if len(set(labels)) != len(labels):
        raise MoodError(f"world labels {', '.join(labels)} repeat: give each world a distinct LABEL=PATH")
    out = check_output_dir(cfg.output)
    json_path = Path(cfg.json) if cfg.json else None
    if json_path is not None and json_path.is_dir():
        raise MoodError(f"--json {json_path} is a folder: pass a file path")
    device = resolve_device(cfg.device)
    splits = {"train": load_dataset(cfg.data), "other": load_dataset(cfg.other)}
    blobs = []
    for label, path in specs:
        blob = load_checkpoint(path, "world")
        for name, d in splits.items():
            check_world(blob, f"{label}={path}", d.env_id, (d.obs_dim, d.act_dim),
                        cfg.data if name == "train" else cfg.other, "evaluate each world on splits of its own env")
        blobs.append((label, path, blob))
    runs = {k: consecutive_run(d) for k, d in splits.items()}
    longest = max(int(r.max()) for r in runs.values())
    horizons = tuple(h for h in cfg.horizons if h <= longest)
    if not horizons:
        raise MoodError(f"every horizon ({', '.join(map(str, cfg.horizons))}) is longer than any run of consecutive "
                        f"steps in {cfg.data} and {cfg.other} (longest {longest}): lower --horizons, or evaluate on "
                        "whole episodes (`mood split --episodes A:B` without --max-rows)")
    run = StageRun(out, asdict(cfg))
    spread = next_state_spread(splits["train"])
    run.open({"horizons_used": list(horizons), "next_state_spread": spread.tolist()})
    notes = []
    if horizons != tuple(cfg.horizons):
        dropped = ", ".join(str(h) for h in cfg.horizons if h not in horizons)
        notes.append(f"horizon(s) {dropped} dropped: no run of consecutive steps in {cfg.data} or {cfg.other} is "
                     f"that long (longest {longest})")
        run.log(notes[-1])
    rows = [row for label, _path, blob in blobs
            for row in _measure(cfg, horizons, label, blob, splits, runs, spread, device, run)]
    md = _markdown(rows, horizons, cfg.diverged)
    out.mkdir(parents=True, exist_ok=True)
    paths = out / "results.md", out / "results.csv", out / "results.png"
    with atomic_write(paths[0]) as tmp:
        tmp.write_text(md)
    write_csv(paths[1], rows)
    _plot(rows, paths[2])
    prov = provenance("eval-model", asdict(cfg), {"data": cfg.data, "other": cfg.other,
                                                  **{f"world:{label}": path for label, path in specs}})
    if json_path is not None:
        with atomic_write(json_path) as tmp:
            tmp.write_text(json.dumps({"rows": rows, "provenance": prov}, indent=2, default=str))
    with atomic_write(out / "provenance.json") as tmp:
        tmp.write_text(json.dumps(prov, indent=2, default=str))
    res = EvalModelResult(out, rows, md, *paths, notes)
    run.finish(res)
    return res


def _measure(cfg: EvalModelConfig, horizons: tuple[int, ...], label: str, blob: dict[str, Any],
             splits: dict[str, TransitionData], runs: dict[str, np.ndarray], spread: Tensor,
             device: torch.device, run: StageRun) -> list[dict[str, Any]]:
    """One world's rows: the one-step MAE and the open-loop error at each horizon, per split."""
    world = world_from_checkpoint(blob).to(device).eval()
    kind = world_label(blob)
    choice = choose_step(world, cfg.step, device)
    run.log(f"{label}: world step {choice.kind} ({choice.reason})")
    predict = point_predictor(world, choice)
    rows: list[dict[str, Any]] = []
    for name, d in splits.items():
        one = one_step_errors(world, d, cfg.rows, device)
        rows.append({"world": label, "kind": kind, "split": name, "measure": "one_step", "horizon": 1,
                     "starts": one["rows"], "s_mae": one["s_next_mae"], "r_mae": one["reward_mae"],
                     "unusable": 1 - one["finite_fraction"], "s_median": float("nan"), "s_p90": float("nan"),
                     "diverged": float("nan"), "step": "eager"})
        for h in horizons:
            e = open_loop_errors(world, d, h, cfg.starts, cfg.seed, device, runs[name], predict, spread,
                                 cfg.diverged)
            rows.append({"world": label, "kind": kind, "split": name, "measure": "open_loop", "horizon": h, **e,
                         "step": choice.kind})
            run.log(f"{label} {name} H={h}: s' {e['s_mae']:.5g} r {e['r_mae']:.5g} diverged {e['diverged']:.3g} "
                    f"({e['starts']} starts)")
    return rows


def _markdown(rows: list[dict[str, Any]], horizons: tuple[int, ...], diverged: float) -> str:
    md = io.StringIO()
    md.write("Mean absolute error of s' (per dimension) and r; one-step over the split's rows, H-step open loop "
             "from the data's state replaying the data's actions\n\n")
    head = " | ".join(f"H={h} s' / r" for h in horizons)
    md.write(f"| world | kind | split | one-step s' / r | {head} |\n|---|---|---|---|{'---|' * len(horizons)}\n")
    keyed = {(r["world"], r["split"], r["measure"], r["horizon"]): r for r in rows}
    for world, kind, split in dict.fromkeys((r["world"], r["kind"], r["split"]) for r in rows):
        one = keyed[(world, split, "one_step", 1)]
        ol = [keyed[(world, split, "open_loop", h)] for h in horizons]
        cells = [f"{e['s_mae']:.4g} / {e['r_mae']:.4g}" for e in ol]
        md.write(f"| {world} | {kind} | {split} | {one['s_mae']:.4g} / {one['r_mae']:.4g} | {' | '.join(cells)} |\n")
    md.write("\nThe open-loop error of s' over the starts: median / 90th percentile of each start's error\n\n")
    head = " | ".join(f"H={h}" for h in horizons)
    md.write(f"| world | split | {head} |\n|---|---|{'---|' * len(horizons)}\n")
    for world, split in dict.fromkeys((r["world"], r["split"]) for r in rows):
        cells = [f"{e['s_median']:.4g} / {e['s_p90']:.4g}"
                 for e in (keyed[(world, split, "open_loop", h)] for h in horizons)]
        md.write(f"| {world} | {split} | {' | '.join(cells)} |\n")
    md.write(f"\nShare of starts diverged (an H-step error above {diverged:g} training-split standard deviations in "
             "some state dimension)\n\n")
    md.write(f"| world | split | {head} |\n|---|---|{'---|' * len(horizons)}\n")
    for world, split in dict.fromkeys((r["world"], r["split"]) for r in rows):
        cells = [f"{keyed[(world, split, 'open_loop', h)]['diverged']:.1%}" for h in horizons]
        md.write(f"| {world} | {split} | {' | '.join(cells)} |\n")
    return md.getvalue()


def _plot(rows: list[dict[str, Any]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), dpi=110, sharey=True)
    for ax, split in zip(axes, ("train", "other"), strict=True):
        for world in dict.fromkeys(r["world"] for r in rows):
            pts = [(r["horizon"], r["s_mae"]) for r in rows
                   if r["world"] == world and r["split"] == split and r["measure"] == "open_loop"]
            ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=world)
        ax.set_title(f"{split} split")
        ax.set_xlabel("horizon H (steps)")
        ax.set_yscale("log")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("open-loop MAE of s' at step H")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    with atomic_write(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
