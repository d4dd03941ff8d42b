"""``mood collect``: a REINFORCE agent learns online in the real env; every transition is recorded.

The episodes are numbered in the order they were played, so ``episodes [0, 2000)`` are
the agent's first 2000 (the paper's low-quality data) and ``[2000, 3000)`` its next 1000.
With ``exhaustive`` (``mood/Grid15x15-v0`` only) no agent plays: the data holds every
(free cell, move) pair of the grid once, each a one-step episode, for the paper's grid experiment.

The same seed gives the same data set bytes whatever ``--threads`` says: torch's matmul reductions
split differently over several threads (a last-bit difference that REINFORCE's updates amplify
over hundreds of episodes), so collect runs its policy math on one thread and restores the
setting after. Each batch runs in :func:`~mood_cli.envs.rollouts.rollout_arrays` with
:class:`~mood_cli.agents.policy.PolicyActor`: the policy's float32 operations in the same order on numpy arrays, so the
bytes are those of the generic torch rollout at a fraction of its per-step cost. The bytes also
depend on the releases of MuJoCo, torch and numpy, recorded in the
``versions`` attribute (``constraints.txt`` pins the documented ones).
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from mood_cli.agents.training import ArrayTrainLoop, make_agent
from mood_cli.core.artifacts import check_output_path, provenance, versions
from mood_cli.core.errors import MoodError
from mood_cli.core.stage import StageRun
from mood_cli.data.datasets import TransitionData, save_dataset
from mood_cli.envs.grid import GRID_ID, exhaustive_transitions
from mood_cli.envs.real import RealEnv, env_facts, resolve_env
from mood_cli.envs.rollouts import EpisodeBatch
from mood_cli.stages.configs import CollectConfig

__all__ = ["CollectConfig", "CollectResult", "run_collect"]


@dataclass
class CollectResult:
    output: Path
    transitions: int
    episodes: int
    mean_return_first: float
    mean_return_last: float
    steps_per_second: float


@contextlib.contextmanager
def one_thread() -> Iterator[None]:
    """Run torch on one intra-op thread inside the block, whatever the global setting, then restore it."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def run_collect(cfg: CollectConfig) -> CollectResult:
    env_id = resolve_env(None, cfg.env, cfg.env_module)
    env_facts(env_id)  # Box spaces, finite bounds: one clear error before anything runs
    if cfg.episodes < 1:
        raise MoodError(f"--episodes must be at least 1, got {cfg.episodes}")
    out = check_output_path(cfg.output)
    if cfg.exhaustive:
        return _collect_exhaustive(cfg, out)
    with one_thread():
        return _collect(cfg, env_id, out)


def _collect(cfg: CollectConfig, env_id: str, out: Path) -> CollectResult:
    """The online REINFORCE collector (see the module docstring)."""
    torch.manual_seed(cfg.seed)
    env = RealEnv(env_id, cfg.batch_episodes)
    agent = make_agent("reinforce", env, {"lr": cfg.lr, "gamma": cfg.gamma,
                                           "batch_episodes": cfg.batch_episodes,
                                           "episodes_per_update": cfg.episodes_per_update})
    run = StageRun(out, asdict(cfg), quiet=cfg.quiet)
    run.open()
    chunks: dict[str, list[np.ndarray]] = {k: [] for k in
                                           ("obs", "act", "rew", "nxt", "term", "trunc", "ep", "ret", "t")}
    returns: list[float] = []

    def record(done: int, batch: EpisodeBatch, stats: dict[str, float]) -> None:
        lengths, rets = batch.lengths.numpy(), batch.returns
        rows = batch.mask.numpy().T  # episode by episode, each in time order (EpisodeBatch.episode_major)
        for key, x in (("obs", batch.obs), ("act", batch.actions), ("rew", batch.rewards), ("nxt", batch.next_obs),
                       ("term", batch.terminated), ("trunc", batch.truncated)):
            chunks[key].append(x.numpy().swapaxes(0, 1)[rows])
        chunks["ep"].append(np.repeat(np.arange(done - batch.n, done), lengths))
        chunks["ret"].append(np.repeat(rets.numpy(), lengths))
        chunks["t"].append(np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths))
        returns.extend(rets.tolist())
        recent = float(np.mean(returns[-100:]))
        run.metric({"episodes": done, "mean_return": float(rets.mean()),
                    "return_last100": recent, "steps": int(lengths.sum()), **stats}, step="episodes")
        bar.advance(batch.n, f"return(last 100) {recent:8.1f}")

    t0 = time.time()
    with run.progress(f"collect {env_id}", cfg.episodes) as bar:
        ArrayTrainLoop(env, agent, cfg.episodes, cfg.seed).run(record)
    elapsed = time.time() - t0
    env.close()
    cat = {k: np.concatenate(v) for k, v in chunks.items()}
    data = TransitionData(
        observations=cat["obs"], actions=cat["act"], rewards=cat["rew"], next_observations=cat["nxt"],
        terminals=cat["term"], timeouts=cat["trunc"] & ~cat["term"], episode_index=cat["ep"].astype(np.int64),
        episode_return=cat["ret"], step_index=cat["t"].astype(np.int64),
        attrs={"env_id": env_id, "seed": cfg.seed, "versions": json.dumps(versions()),
               "provenance": json.dumps(provenance("collect", asdict(cfg), {}))},
    )
    save_dataset(data, out)
    res = CollectResult(out, len(data), cfg.episodes, float(np.mean(returns[:100])),
                        float(np.mean(returns[-100:])), len(data) / max(elapsed, 1e-9))
    run.finish(res)
    return res


def _collect_exhaustive(cfg: CollectConfig, out: Path) -> CollectResult:
    """Every (free cell, move) pair of the grid once; ``timeouts`` marks the cut after one step."""
    if cfg.env != GRID_ID:
        raise MoodError(f"--exhaustive enumerates every state-action pair of a discrete env and only {GRID_ID} "
                        f"has one: drop --exhaustive to collect on {cfg.env}")
    t0 = time.time()
    tr = exhaustive_transitions()
    n = len(tr["rewards"])
    data = TransitionData(**tr, timeouts=~tr["terminals"], episode_index=np.arange(n, dtype=np.int64),
                          episode_return=tr["rewards"].copy(), step_index=np.zeros(n, dtype=np.int64),
                          attrs={"env_id": cfg.env, "seed": cfg.seed, "versions": json.dumps(versions()),
                                 "provenance": json.dumps({"stage": "collect", "config": asdict(cfg),
                                                           "inputs": {}})})
    save_dataset(data, out)
    rets = data.rewards
    return CollectResult(out, n, n, float(rets[:100].mean()), float(rets[-100:].mean()),
                         n / max(time.time() - t0, 1e-9))
