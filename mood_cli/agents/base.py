"""The interface every policy-learning algorithm implements, so stages train any of them the same way.

A :class:`RolloutAgent` (REINFORCE, PPO) learns from batches of episodes that a :class:`TrainLoop`
rolls out in any :class:`~mood_cli.envs.rollouts.BatchEnv`; an :class:`OfflineAgent` (OptiDICE)
takes gradient steps on a fixed data set. Both return, per update, the statistics named in
``stat_keys`` (losses, and what the algorithm's reference implementation logs), which the stage
averages over the updates between two metrics rows and writes to ``metrics.csv``. ``state_dict`` /
``load_state_dict`` hold everything a resumed run needs (networks and optimisers).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import torch

from mood_cli.agents.policy import GaussianPolicy
from mood_cli.envs.rollouts import EpisodeBatch

__all__ = ["Agent", "RolloutAgent", "OfflineAgent"]


@runtime_checkable
class Agent(Protocol):
    name: str
    #: the algorithm's hyper-parameters (a dataclass of :mod:`mood_cli.agents.configs`)
    config: Any
    policy: GaussianPolicy
    #: the statistics every update returns, in metrics.csv's column order
    stat_keys: tuple[str, ...]

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


@runtime_checkable
class RolloutAgent(Agent, Protocol):
    def update(self, batch: EpisodeBatch) -> dict[str, float]: ...


@runtime_checkable
class OfflineAgent(Agent, Protocol):
    def train(self, steps: int, gen: torch.Generator) -> dict[str, float]: ...
