"""A user's own env, reached by mood as ``tests.toy_env:PointMass-v0``: a point mass on a rail.

State (x, v), action a (force) in [-1, 1], dt = 0.1:

    v' = v + dt a,   x' = x + dt v',   reward 1 per step,   terminated when |x'| > 1.
"""

from __future__ import annotations

import gymnasium
import numpy as np
from gymnasium import spaces

__all__ = ["PointMassEnv"]


class PointMassEnv(gymnasium.Env):
    """Keep the mass on the rail: +1 a step until it leaves [-1, 1] or 100 steps pass."""

    def __init__(self) -> None:
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.state = np.zeros(2)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.state = self.np_random.uniform(-0.5, 0.5, 2)
        return self.state.copy(), {}

    def step(self, action):
        x, v = self.state
        v = v + 0.1 * float(np.clip(action, -1, 1)[0])
        x = x + 0.1 * v
        self.state = np.array([x, v])
        return self.state.copy(), 1.0, bool(abs(x) > 1.0), False, {}


if "PointMass-v0" not in gymnasium.registry:
    gymnasium.register(id="PointMass-v0", entry_point=PointMassEnv, max_episode_steps=100)
