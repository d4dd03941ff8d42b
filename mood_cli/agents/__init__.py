"""Policy-learning algorithms. Each knows only the :class:`~mood_cli.rollouts.BatchEnv` protocol,
never whether it runs in the real env or in a learned world model."""

from .reinforce import Reinforce, ReinforceConfig
from .training import TrainLoop, make_agent

__all__ = ["Reinforce", "ReinforceConfig", "TrainLoop", "make_agent"]
