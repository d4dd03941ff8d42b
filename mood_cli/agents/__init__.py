"""Policy-learning algorithms. Each knows only the :class:`~mood_cli.envs.rollouts.BatchEnv` protocol,
never whether it runs in the real env or in a learned world model."""

from mood_cli.agents.ppo import PPO, PPOConfig
from mood_cli.agents.reinforce import Reinforce, ReinforceConfig
from mood_cli.agents.training import ALGOS, TrainLoop, make_agent

__all__ = ["PPO", "PPOConfig", "Reinforce", "ReinforceConfig", "ALGOS", "TrainLoop", "make_agent"]
