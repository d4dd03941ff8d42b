"""The episode loop shared by every algorithm: roll out a batch, update, report; for one run or several side by side."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from typing import Any

import torch
from torch import Tensor

from mood_cli.agents.base import RolloutAgent
from mood_cli.agents.policy import GaussianPolicy, PolicyActor
from mood_cli.agents.ppo import PPO, PPOConfig
from mood_cli.agents.reinforce import Reinforce, ReinforceConfig
from mood_cli.core.errors import MoodError
from mood_cli.core.rng import RngStream
from mood_cli.envs.rollouts import (
    BatchEnv,
    EpisodeBatch,
    JointStep,
    rollout,
    rollout_arrays,
    rollout_together,
    step_each,
)

__all__ = ["TrainLoop", "ArrayTrainLoop", "make_agent", "ALGOS", "episode_seed", "train_together", "StreamPolicy",
           "OnBatch"]

ALGOS: dict[str, tuple[type, type]] = {"reinforce": (Reinforce, ReinforceConfig), "ppo": (PPO, PPOConfig)}
#: ``on_batch(episodes_done, batch, stats)``, called after every update
OnBatch = Callable[[int, EpisodeBatch, dict[str, float]], None]


def episode_seed(seed: int, episode: int) -> int:
    """The reset seed of episode ``episode`` of a run seeded ``seed`` (distinct per episode)."""
    return seed * 1_000_003 + episode


def make_agent(algo: str, env: BatchEnv, overrides: dict[str, Any] | None = None) -> RolloutAgent:
    """Build an algorithm and a fresh policy sized for ``env``; ``overrides`` set config fields."""
    if algo not in ALGOS:
        raise MoodError(f"unknown algorithm '{algo}': choose one of {', '.join(ALGOS)}")
    agent_cls, cfg_cls = ALGOS[algo]
    names = {f.name for f in fields(cfg_cls)}
    cfg = cfg_cls(**{k: v for k, v in (overrides or {}).items() if k in names and v is not None})
    policy = GaussianPolicy(env.obs_dim, env.act_dim, env.action_low.tolist(), env.action_high.tolist(),
                            hidden=tuple(cfg.hidden))
    return agent_cls(policy, cfg)


@dataclass
class TrainLoop:
    """Train ``agent`` for ``episodes`` episodes in ``env``, ``agent.config.batch_episodes`` at a time.

    ``on_batch(episodes_done, batch, stats)`` is called after every update; it is where
    stages record data, evaluate in the real env and write metrics. A non-finite loss (a statistic
    named ``*loss``) stops the run with a clear error.
    """

    env: BatchEnv
    agent: RolloutAgent
    episodes: int
    seed: int
    device: torch.device | str = "cpu"

    def batch_size(self, done: int) -> int:
        """The episodes of the next batch after ``done``."""
        return min(self.agent.config.batch_episodes, self.episodes - done)

    def learn(self, done: int, batch: EpisodeBatch) -> dict[str, float]:
        """One update on ``batch``, the batch that follows ``done`` episodes; its statistics."""
        stats = self.agent.update(batch)
        for k, v in stats.items():
            if k.endswith("loss") and not math.isfinite(v):
                raise MoodError(f"training diverged at episode {done + batch.n} ({k} = {v}): "
                                "lower the learning rate")
        return stats

    def rollout(self, n: int, seed: int) -> EpisodeBatch:
        return rollout(self.env, self.agent.policy, n, seed, device=self.device)

    def run(self, on_batch: OnBatch, start: int = 0) -> None:
        done = start
        while done < self.episodes:
            n = self.batch_size(done)
            batch = self.rollout(n, episode_seed(self.seed, done))
            stats = self.learn(done, batch)
            done += n
            on_batch(done, batch, stats)


class ArrayTrainLoop(TrainLoop):
    """:class:`TrainLoop` in an env that steps numpy arrays (:class:`~mood_cli.envs.rollouts.ArrayEnv`, the
    real envs), rolled out by :func:`~mood_cli.envs.rollouts.rollout_arrays` with a :class:`PolicyActor`:
    the same batches bit for bit at a fraction of the per-step cost (``mood collect``)."""

    def rollout(self, n: int, seed: int) -> EpisodeBatch:
        return rollout_arrays(self.env, PolicyActor(self.agent.policy), n, seed)


class StreamPolicy:
    """A policy that samples on its run's own :class:`~mood_cli.core.rng.RngStream`."""

    def __init__(self, policy: GaussianPolicy, rng: RngStream) -> None:
        self.policy, self.rng = policy, rng

    def sample(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        with self.rng.active():
            return self.policy.sample(obs, deterministic)

    def to_env(self, raw: Tensor) -> Tensor:
        return self.policy.to_env(raw)


def train_together(loops: Sequence[TrainLoop], on_batch: Sequence[OnBatch], starts: Sequence[int],
                   rngs: Sequence[RngStream], step: JointStep = step_each) -> None:
    """Several runs (one per seed) side by side, each as its own :meth:`TrainLoop.run` would train it.

    Each round rolls out the next batch of every unfinished run in one :func:`rollout_together`
    (``step`` advances all their envs at once: one world-model step for envs of one world), then each
    run learns from its batch and calls its ``on_batch``. Everything a run draws from torch's global
    generator (policy samples, PPO's minibatch order) it draws on its own stream ``rngs[i]``, and its
    episodes' reset seeds are :func:`episode_seed`'s for its own seed.
    """
    done = list(starts)
    while live := [i for i, loop in enumerate(loops) if done[i] < loop.episodes]:
        ns = [loops[i].batch_size(done[i]) for i in live]
        batches = rollout_together([loops[i].env for i in live],
                                   [StreamPolicy(loops[i].agent.policy, rngs[i]) for i in live], ns,
                                   [episode_seed(loops[i].seed, done[i]) for i in live], step,
                                   device=loops[live[0]].device)
        for i, n, batch in zip(live, ns, batches, strict=True):
            with rngs[i].active():
                stats = loops[i].learn(done[i], batch)
                done[i] += n
                on_batch[i](done[i], batch, stats)
