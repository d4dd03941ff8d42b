"""Any world checkpoint as a standard gymnasium environment, ``mood/World-v0``.

Example (it needs a world checkpoint of ``mood fit-mapper``, so the test suite skips it):
    >>> import gymnasium, mood_cli
    >>> env = gymnasium.make("mood/World-v0", world="runs/ip/world.pt")  # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())  # doctest: +SKIP

``terminated`` is the env's own termination rule applied to the predicted next state;
``truncated`` is set when the step's log-likelihood is below the threshold ``c`` (or the
model returned a non-finite value; ``ModelEnv``'s ``cut="bootstrap"``, so the learner decides what a
cut means), or at the time limit. ``info["log_p"]`` holds the
log-likelihood (``inf`` for models without a density). It vectorises with
``gymnasium.make_vec("mood/World-v0", num_envs=8, world=...)``. ``step`` says how the world's step runs
(:mod:`mood_cli.models.steps`): ``auto`` (the default) runs a flow world's step in numba kernels on the CPU,
which matters most here, one row a step; ``eager``, ``fused`` and ``compiled`` choose one;
``env.unwrapped.model_env.step_choice`` says which runs. ``compile=True`` and ``fused=True`` are the deprecated
spellings of ``step="compiled"`` and ``step="fused"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from mood_cli.models.worlds import load_world
from mood_cli.models.worlds.model_env import ModelEnv

__all__ = ["WorldEnv", "ENV_ID"]

ENV_ID = "mood/World-v0"


class WorldEnv(gym.Env):
    """One episode at a time in a learned world model (the batched :class:`ModelEnv` with n = 1)."""

    metadata = {"render_modes": []}

    def __init__(self, world: str | Path, logp_threshold: float | None = None,
                 max_episode_steps: int | None = None, device: str = "cpu", step: str = "auto",
                 compile: bool = False, fused: bool = False) -> None:
        if compile or fused:
            step = "compiled" if compile else "fused"
        model, blob = load_world(world)
        c = logp_threshold if logp_threshold is not None else blob.get("logp_threshold")
        self.model_env = ModelEnv(model, blob["start_states"], float("-inf") if c is None else c,
                                  max_episode_steps, device, cut="bootstrap", step=step)
        facts = blob["facts"]
        n = int(facts["obs_dim"])
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = gym.spaces.Box(np.asarray(facts["action_low"], np.float32),
                                           np.asarray(facts["action_high"], np.float32))
        self.env_id = facts["env_id"]
        self._t = 0
        self._idx = torch.zeros(1, dtype=torch.long)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self._t = 0
        obs = self.model_env.reset(1, int(self.np_random.integers(2**31 - 1)))
        return obs[0].cpu().numpy().astype(np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        a = np.clip(np.asarray(action, np.float32), self.action_space.low, self.action_space.high)
        res = self.model_env.step(self._idx, torch.as_tensor(a)[None])
        self._t += 1
        truncated = bool(res.truncated[0]) or self._t >= self.model_env.max_steps
        info = {"ood": bool(res.ood[0]), "log_p": float(res.log_p[0])}
        return (res.obs[0].cpu().numpy().astype(np.float32), float(res.reward[0]), bool(res.terminated[0]),
                truncated, info)
