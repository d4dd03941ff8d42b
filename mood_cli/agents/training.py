"""The episode loop shared by every algorithm: roll out a batch, update, report."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, fields
from typing import Any

import torch

from mood_cli.agents.base import RolloutAgent
from mood_cli.agents.policy import GaussianPolicy
from mood_cli.agents.ppo import PPO, PPOConfig
from mood_cli.agents.reinforce import Reinforce, ReinforceConfig
from mood_cli.core.errors import MoodError
from mood_cli.envs.rollouts import BatchEnv, EpisodeBatch, rollout

__all__ = ["TrainLoop", "make_agent", "ALGOS", "episode_seed"]

ALGOS: dict[str, tuple[type, type]] = {"reinforce": (Reinforce, ReinforceConfig), "ppo": (PPO, PPOConfig)}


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

    def run(self, on_batch: Callable[[int, EpisodeBatch, dict[str, float]], None],
            start: int = 0) -> None:
        done = start
        while done < self.episodes:
            n = min(self.agent.config.batch_episodes, self.episodes - done)
            batch = rollout(self.env, self.agent.policy, n, episode_seed(self.seed, done), device=self.device)
            stats = self.agent.update(batch)
            for k, v in stats.items():
                if k.endswith("loss") and not math.isfinite(v):
                    raise MoodError(f"training diverged at episode {done + n} ({k} = {v}): "
                                    "lower the learning rate")
            done += n
            on_batch(done, batch, stats)
