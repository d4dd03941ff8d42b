"""Policy-learning algorithms. Each knows only the :class:`~mood_cli.rollouts.BatchEnv` protocol,
never whether it runs in the real env or in a learned world model."""

from .ppo import PPO, PPOConfig
from .reinforce import Reinforce, ReinforceConfig
from .training import ALGOS, TrainLoop, make_agent

__all__ = ["PPO", "PPOConfig", "Reinforce", "ReinforceConfig", "ALGOS", "TrainLoop", "make_agent"]
