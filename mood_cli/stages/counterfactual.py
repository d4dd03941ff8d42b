r"""``mood counterfactual``: "what if" queries on the factual rows of a data set, optionally checked by the simulator.

For each factual row ``(s, a, s', r)`` the intervention sets the action to ``a*`` (``--actions``: the row's
own, which is the identity intervention; uniform in the action bounds; another row's; a policy's; zeros)
and any ``--do NAME=VALUE`` variable of the world's graph. The answer is either

- the **counterfactual** (``--query counterfactual``, flow worlds): abduct ``u = F(s, a, s', r)``, set the
  intervened variables, decode their descendants with the factual noise
  (:mod:`mood_cli.models.counterfactual`); or
- the **interventional** prediction (``--query interventional``, every world): the world's point
  prediction from ``(s*, a*)``, the factual ``s'`` and ``r`` unused.

``log p`` of the answer's tuple is reported (so an answer outside the support shows), and, with a flow
world fitted with a graph (``WORLD`` itself or ``--support``), the factor :math:`\log p(s^*, a^*)`: a row is
*in support* when it is at least :math:`c_{sa}`, the world's ``logp_quantile`` quantile (default 0.01, the
quantile its ``c`` is) of :math:`\log p(s, a)` over the data set's factual rows.

``--truth`` (MuJoCo envs) adds the simulator's answer (:mod:`mood_cli.envs.restore`): a row whose restored
state does not reproduce its factual ``s'`` and ``r`` to ``1e-6 max(1, |x|)`` (or whose velocities sit at the
observation's clip) is flagged and left out of the errors, which are the mean absolute errors of ``s'``
(over rows and dimensions) and ``r``, overall and split by support. An unusable answer (non-finite or
exploded) is scored as ``s' = s, r = 0``, as a model rollout treats it.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mood_cli.core.artifacts import atomic_write, check_output_path, load_checkpoint, provenance
from mood_cli.core.errors import MoodError
from mood_cli.core.fitting import resolve_device
from mood_cli.data.datasets import TransitionData, load_dataset
from mood_cli.envs.real import resolve_env
from mood_cli.envs.restore import RESTORE_TOL, Simulator, check_restoration
from mood_cli.graphs.format import REWARD, next_name
from mood_cli.models.counterfactual import block_log_prob
from mood_cli.models.worlds import WorldModel, load_world
from mood_cli.models.worlds.base import usable
from mood_cli.models.worlds.flow import FlowWorld
from mood_cli.stages.configs import CounterfactualConfig

__all__ = ["QUERIES", "ACTION_SOURCES", "CounterfactualConfig", "CounterfactualResult", "variable_names",
           "parse_do", "choose_actions", "run_counterfactual"]

QUERIES = ("counterfactual", "interventional")
ACTION_SOURCES = ("data", "random", "shuffled", "zero")  # or a policy checkpoint's path
CHUNK = 4096


@dataclass
class CounterfactualResult:
    output: Path
    summary: dict[str, Any]


def variable_names(blob: dict[str, Any]) -> tuple[list[str], list[str]]:
    """``(names, intervenable)`` of a world checkpoint: the tuple's variables in the flow's order, from its
    graph or else its env's facts; ``intervenable`` is every name for a counterfactual query."""
    graph = blob.get("graph") or {}
    facts = blob["facts"]
    state = list(graph.get("state") or facts.get("state_names") or [f"s{i}" for i in range(facts["obs_dim"])])
    action = list(graph.get("action") or facts.get("action_names") or [f"a{i}" for i in range(facts["act_dim"])])
    return [*state, *action, *map(next_name, state), REWARD], [*state, *action]


def parse_do(assignments: list[tuple[str, float]], names: list[str], allowed: list[str], facts: dict[str, Any],
             query: str) -> dict[int, float]:
    """``--do NAME=VALUE`` pairs as ``{variable index: value}``, checked against the names and bounds."""
    n = int(facts["obs_dim"])
    out: dict[int, float] = {}
    for name, value in assignments:
        if name not in names:
            raise MoodError(f"--do {name}: no variable of that name in the world's graph; known are "
                            f"{', '.join(names)}")
        if name not in allowed and query == "interventional":
            raise MoodError(f"--do {name}: an interventional query sets state and action variables only "
                            f"({', '.join(allowed)}); use --query counterfactual to set {name}")
        if not math.isfinite(value):
            raise MoodError(f"--do {name}={value}: the value must be finite")
        i = names.index(name)
        if i in out:
            raise MoodError(f"--do {name} is given twice: give each variable one value")
        if n <= i < n + int(facts["act_dim"]):
            lo, hi = facts["action_low"][i - n], facts["action_high"][i - n]
            if not lo <= value <= hi:
                raise MoodError(f"--do {name}={value:g} is outside the action bounds [{lo:g}, {hi:g}] of "
                                f"{facts['env_id']}: pass a value inside them")
        out[i] = value
    return out


def choose_actions(source: str, data: TransitionData, rows: np.ndarray, facts: dict[str, Any],
                   seed: int) -> np.ndarray:
    """The alternative action ``a*`` (len(rows), |a|) of each factual row, from ``--actions``."""
    low, high = np.asarray(facts["action_low"], np.float32), np.asarray(facts["action_high"], np.float32)
    own = data.actions[rows].astype(np.float32)
    gen = torch.Generator().manual_seed(seed + 1)
    if source == "data":
        return own
    if source == "zero":
        if ((low > 0) | (high < 0)).any():
            raise MoodError(f"--actions zero: 0 is outside the action bounds of {facts['env_id']}")
        return np.zeros_like(own)
    if source == "random":
        u = torch.rand(own.shape, generator=gen).numpy()
        return (low + u * (high - low)).astype(np.float32)
    if source == "shuffled":
        if len(rows) < 2:
            raise MoodError("--actions shuffled needs at least 2 rows: raise --rows")
        perm = torch.randperm(len(rows), generator=gen).numpy()
        return own[np.roll(perm, 1)][np.argsort(perm)]  # each row gets another row's action
    if not source.endswith(".pt"):
        raise MoodError(f"--actions '{source}' is not one of {', '.join(ACTION_SOURCES)} or a policy "
                        "checkpoint POLICY.pt")
    from mood_cli.agents.policy import GaussianPolicy

    blob = load_checkpoint(source, "policy")
    pc = blob["policy_config"]
    if blob.get("env_id") != facts["env_id"] or (pc["obs_dim"], pc["act_dim"]) != (facts["obs_dim"],
                                                                                    facts["act_dim"]):
        raise MoodError(f"policy {source} acts on {blob.get('env_id')} ({pc['obs_dim']}/{pc['act_dim']} "
                        f"state/action dimensions) but the world is of {facts['env_id']}: pass a policy "
                        "trained on that env")
    policy = GaussianPolicy.from_checkpoint(blob).eval()
    return policy.act(torch.as_tensor(data.observations[rows], dtype=torch.float32)).numpy()


def _support_world(cfg: CounterfactualConfig, world: WorldModel, blob: dict, data: TransitionData
                   ) -> tuple[FlowWorld | None, dict | None]:
    if cfg.support is None:
        causal = isinstance(world, FlowWorld) and world.flow.adjacency is not None
        return (world, blob) if causal else (None, None)
    sw, sblob = load_world(cfg.support, data.env_id, (data.obs_dim, data.act_dim), cfg.data, what="--support world")
    if not isinstance(sw, FlowWorld) or sw.flow.adjacency is None:
        raise MoodError(f"--support {cfg.support} is a {sw.kind} world without a causal flow: pass a MOOD-CRL "
                        "world (a flow fitted with --graph)")
    return sw, sblob


def _batched(fn, *arrays: torch.Tensor) -> list[torch.Tensor]:
    outs = [fn(*(a[i:i + CHUNK] for a in arrays)) for i in range(0, len(arrays[0]), CHUNK)]
    return [torch.cat(parts) for parts in zip(*outs, strict=True)]


def _mae(pred_s: np.ndarray, pred_r: np.ndarray, s: np.ndarray, true_s: np.ndarray, true_r: np.ndarray,
         mask: np.ndarray) -> dict[str, float]:
    ok = usable(torch.as_tensor(pred_s), torch.as_tensor(pred_r)).numpy()
    ps = np.where(ok[:, None], pred_s, s)
    pr = np.where(ok, pred_r, 0.0)
    k = int(mask.sum())
    if k == 0:
        return {"rows": 0, "s_next_mae": float("nan"), "reward_mae": float("nan"), "unusable": 0}
    return {"rows": k, "s_next_mae": float(np.abs(ps - true_s)[mask].mean()),
            "reward_mae": float(np.abs(pr - true_r)[mask].mean()), "unusable": int((~ok & mask).sum())}


def _check_query(cfg: CounterfactualConfig) -> list[str]:
    """The option checks that need no file; returns the stage's input paths."""
    if cfg.query not in QUERIES:
        raise MoodError(f"--query '{cfg.query}' is not one of {', '.join(QUERIES)}")
    if cfg.rows is not None and cfg.rows < 1:
        raise MoodError(f"--rows must be at least 1, got {cfg.rows}")
    inputs = [cfg.world, cfg.data] + [p for p in (cfg.support,) if p]
    if cfg.actions.endswith(".pt"):
        inputs.append(cfg.actions)
    return inputs


def _intervention(cfg: CounterfactualConfig, data: TransitionData, facts: dict[str, Any], do: dict[int, float],
                  rows: np.ndarray) -> tuple[dict[str, np.ndarray], dict[int, Any]]:
    """The factual columns, ``s*`` and ``a*`` of the rows, and the full ``do`` of the counterfactual query."""
    n, m = data.obs_dim, data.act_dim
    a_star = choose_actions(cfg.actions, data, rows, facts, cfg.seed).copy()
    s = data.observations[rows].astype(np.float32)
    full_do: dict[int, Any] = {n + j: a_star[:, j] for j in range(m)}
    full_do.update(do)  # a --do on an action overrides --actions in that dimension
    s_star = s.copy()
    for i, v in do.items():
        if i < n:
            s_star[:, i] = v
        elif i < n + m:
            a_star[:, i - n] = v
    cols = {"row_index": rows.astype(np.int64), "observations": s, "actions": data.actions[rows].astype(np.float32),
            "next_observations": data.next_observations[rows].astype(np.float32),
            "rewards": data.rewards[rows].astype(np.float32), "do_observations": s_star, "do_actions": a_star}
    return cols, full_do


@torch.no_grad()
def _answer(cfg: CounterfactualConfig, world: WorldModel, cols: dict[str, np.ndarray], full_do: dict[int, Any],
            n: int, m: int, device: torch.device) -> dict[str, np.ndarray]:
    """The answer's columns ``cf_*``: the counterfactual tuple, or the interventional prediction from (s*, a*)."""
    T = {k: torch.as_tensor(cols[k], device=device) for k in ("observations", "actions", "next_observations",
                                                              "rewards", "do_observations", "do_actions")}
    if cfg.query == "counterfactual":
        x = torch.cat([T["observations"], T["actions"], T["next_observations"], T["rewards"][:, None]], dim=1)
        do_t = {k: torch.as_tensor(v, device=device) if isinstance(v, np.ndarray) else v for k, v in full_do.items()}
        xs, logps = [], []
        for i in range(0, len(x), CHUNK):
            chunk_do = {k: (v[i:i + CHUNK] if isinstance(v, torch.Tensor) else v) for k, v in do_t.items()}
            x_cf, lp = world.counterfactual_tuple(x[i:i + CHUNK], chunk_do)
            xs.append(x_cf)
            logps.append(lp)
        x_cf, log_p = torch.cat(xs), torch.cat(logps)
        cf_s, cf_a, cf_s2, cf_r = x_cf[:, :n], x_cf[:, n:n + m], x_cf[:, n + m:2 * n + m], x_cf[:, -1]
    else:
        cf_s, cf_a = T["do_observations"], T["do_actions"]
        cf_s2, cf_r, log_p = _batched(world.interventional, cf_s, cf_a)  # a flow's log p of its answer
    return {k: v.detach().cpu().numpy().astype(np.float32) for k, v in (
        ("cf_observations", cf_s), ("cf_actions", cf_a), ("cf_next_observations", cf_s2), ("cf_rewards", cf_r),
        ("cf_log_prob", log_p))}


@torch.no_grad()
def _support_split(cfg: CounterfactualConfig, sw: FlowWorld, sblob: dict, data: TransitionData,
                   cols: dict[str, np.ndarray], device: torch.device) -> dict[str, Any]:
    """``log p(s*, a*)`` per row and the in-support flags (at least the ``logp_quantile`` of the data's)."""
    n, m = data.obs_dim, data.act_dim
    q = float(sblob.get("logp_quantile") or 0.01)
    sw = sw.to(device)
    s_star, a_star = (torch.as_tensor(cols[k], device=device) for k in ("do_observations", "do_actions"))
    x_sa = torch.cat([s_star, a_star, s_star, torch.zeros(len(s_star), 1, device=device)], 1)
    lp_sa = torch.cat([block_log_prob(sw.flow, x_sa[i:i + CHUNK], n + m) for i in range(0, len(x_sa), CHUNK)])
    total = len(data)
    ref_rows = np.sort(np.random.default_rng(cfg.seed + 2).choice(total, min(total, 20_000), replace=False))
    ref = torch.as_tensor(data.tuples()[ref_rows], device=device)
    lp_ref = torch.cat([block_log_prob(sw.flow, ref[i:i + CHUNK], n + m) for i in range(0, len(ref), CHUNK)])
    c_sa = torch.quantile(lp_ref.double(), q).item()
    cols["support_log_prob"] = lp_sa.cpu().numpy().astype(np.float32)
    cols["in_support"] = (cols["support_log_prob"] >= c_sa) & np.isfinite(cols["support_log_prob"])
    return {"support_world": cfg.support or cfg.world, "support_quantile": q, "support_threshold": c_sa,
            "in_support": int(cols["in_support"].sum())}


def _truth(sim: Simulator, cols: dict[str, np.ndarray]) -> dict[str, Any]:
    """The simulator's answer from each restored state (added to ``cols``) and each split's errors."""
    s, a, s2, r = (cols[k] for k in ("observations", "actions", "next_observations", "rewards"))
    try:
        ok, err = check_restoration(sim, s, a, s2, r)
        t_s2, t_r, t_ok = sim.step(cols["cf_observations"], cols["cf_actions"])
    finally:
        sim.close()
    ok &= t_ok
    cols.update(restore_error=err, restored=ok, truth_next_observations=t_s2, truth_rewards=t_r)
    restore = {"tolerance": RESTORE_TOL, "restored": int(ok.sum()), "failed": int((~ok).sum()),
               "clipped_velocity": int(sim.clipped(s).sum()),
               "max_error_restored": float(err[ok].max()) if ok.any() else float("nan")}
    truth = (np.nan_to_num(t_s2), np.nan_to_num(t_r))
    pred = (cols["cf_next_observations"].astype(np.float64), cols["cf_rewards"].astype(np.float64))
    errs = {"all": _mae(*pred, cols["cf_observations"], *truth, ok)}
    if "in_support" in cols:
        inside = cols["in_support"]
        errs["in_support"] = _mae(*pred, cols["cf_observations"], *truth, ok & inside)
        errs["out_of_support"] = _mae(*pred, cols["cf_observations"], *truth, ok & ~inside)
    return {"restore": restore, "errors": errs}


def _write(cfg: CounterfactualConfig, out: Path, env_id: str, names: list[str], cols: dict[str, np.ndarray],
           summary: dict[str, Any]) -> None:
    """OUT.h5 (every column, the variables, the summary, provenance) and ``--json``, each atomically."""
    import h5py

    prov = provenance("counterfactual", asdict(cfg), {"world": cfg.world, "data": cfg.data,
                                                       **({"support": cfg.support} if cfg.support else {}),
                                                       **({"policy": cfg.actions} if cfg.actions.endswith(".pt")
                                                          else {})})
    with atomic_write(out) as tmp, h5py.File(tmp, "w") as f:
        for k, v in cols.items():
            f.create_dataset(k, data=v)
        f.attrs["env_id"] = env_id
        f.attrs["variables"] = json.dumps(names)
        f.attrs["summary"] = json.dumps(summary, default=float)
        f.attrs["provenance"] = json.dumps(prov, default=str)
    if cfg.json:
        with atomic_write(cfg.json) as tmp:
            tmp.write_text(json.dumps(summary, indent=2, default=float))


def run_counterfactual(cfg: CounterfactualConfig) -> CounterfactualResult:
    """Answer the query for every selected row; write OUT.h5 (and ``--json``) atomically."""
    inputs = _check_query(cfg)
    out = check_output_path(cfg.output, inputs)
    if cfg.json:
        check_output_path(cfg.json, inputs)
    device = resolve_device(cfg.device)
    data = load_dataset(cfg.data)
    world, blob = load_world(cfg.world, data.env_id, (data.obs_dim, data.act_dim), cfg.data)
    facts = blob["facts"]
    env_id = resolve_env(data.env_id or facts["env_id"], cfg.env, cfg.env_module,
                         cfg.data if data.env_id else f"the world {cfg.world}")
    if cfg.query == "counterfactual" and not isinstance(world, FlowWorld):
        raise MoodError(f"a {world.kind} world cannot answer counterfactual queries (it has no invertible model "
                        "of the tuple to abduct the noise from): pass --query interventional, or a flow world")
    names, state_action = variable_names(blob)
    do = parse_do(cfg.do, names, state_action, facts, cfg.query)
    sim = Simulator(env_id) if cfg.truth else None  # refuses an env it cannot restore, before any work
    if sim is not None:
        late = [names[i] for i in do if i >= len(state_action)]
        if late:
            raise MoodError(f"--truth steps the simulator from (s*, a*): it cannot hold {', '.join(late)} fixed; "
                            "drop --truth or intervene on state and action variables only")
    support_world, support_blob = _support_world(cfg, world, blob, data)
    total = len(data)
    rows = np.arange(total) if cfg.rows is None or cfg.rows >= total else np.sort(
        np.random.default_rng(cfg.seed).choice(total, cfg.rows, replace=False))
    cols, full_do = _intervention(cfg, data, facts, do, rows)
    cols.update(_answer(cfg, world.to(device), cols, full_do, data.obs_dim, data.act_dim, device))
    summary: dict[str, Any] = {"env_id": env_id, "world": cfg.world, "world_kind": world.kind,
                               "query": cfg.query, "actions": cfg.actions,
                               "do": {names[i]: v for i, v in do.items()}, "rows": len(rows),
                               "logp_threshold": blob.get("logp_threshold")}
    c, lp = blob.get("logp_threshold"), cols["cf_log_prob"]
    if c is not None and np.isfinite(lp).any():
        summary["answer_below_c"] = int((lp < c).sum())
    if support_world is not None:
        summary.update(_support_split(cfg, support_world, support_blob, data, cols, device))
    if sim is not None:
        summary.update(_truth(sim, cols))
    _write(cfg, out, env_id, names, cols, summary)
    return CounterfactualResult(out, summary)
