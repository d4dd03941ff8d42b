"""Policy-learning algorithms. Each rollout algorithm knows only the :class:`~mood_cli.envs.rollouts.BatchEnv`
protocol, never whether it runs in the real env or in a learned world model; the offline agents (OptiDICE, IQL,
TD3+BC, CQL) see a data set alone.

The names below are imported on first use, so that :mod:`mood_cli.agents.configs` (torch-free) can be
read by the command line without importing torch.
"""

from importlib import import_module
from typing import Any

__all__ = ["PPO", "PPOConfig", "Reinforce", "ReinforceConfig", "ALGOS", "TrainLoop", "make_agent", "IQL", "IQLConfig",
           "TD3BC", "TD3BCConfig", "CQL", "CQLConfig"]

_HOME = {"PPO": "ppo", "PPOConfig": "configs", "Reinforce": "reinforce", "ReinforceConfig": "configs",
         "ALGOS": "training", "TrainLoop": "training", "make_agent": "training", "IQL": "iql", "IQLConfig": "configs",
         "TD3BC": "td3bc", "TD3BCConfig": "configs", "CQL": "cql", "CQLConfig": "configs"}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(f"{__name__}.{_HOME[name]}"), name)
