"""The real environments: ``gymnasium.make`` with clear errors, an env's facts as data, and a batch of envs."""

from __future__ import annotations

import sys
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import torch
from torch import Tensor

from mood_cli.core.errors import MoodError
from mood_cli.envs.rollouts import StepResult
from mood_cli.envs.specs import env_spec

__all__ = ["KNOWN_MUJOCO_WARNINGS", "make_env", "env_facts", "RealEnv"]

#: MuJoCo warnings that say nothing to a mood user: gymnasium's own half_cheetah.xml uses the
#: ``settotalmass`` attribute that MuJoCo 4 deprecates, once per env instance.
KNOWN_MUJOCO_WARNINGS = ("compiler attribute 'settotalmass' is deprecated",)


def _mujoco_warning(message: str) -> None:
    """MuJoCo's warnings on stderr, less the known ones, and no ``MUJOCO_LOG.TXT`` in the cwd."""
    if not any(known in message for known in KNOWN_MUJOCO_WARNINGS):
        print(f"MuJoCo warning: {message}", file=sys.stderr)


def make_env(env_id: str, seed: int | None = None) -> gym.Env:
    """``gymnasium.make`` with one clear error line for an unknown or broken id.

    MuJoCo's default warning handler prints every warning and appends it to ``MUJOCO_LOG.TXT`` in
    the working directory; unless the caller installed a handler of their own, mood routes them
    through :func:`_mujoco_warning` instead.
    """
    env_spec(env_id)
    # MuJoCo deprecates mju_user_warning for mju_setLogHandler: where a binding has dropped it, skip.
    get, put = getattr(mujoco, "get_mju_user_warning", None), getattr(mujoco, "set_mju_user_warning", None)
    if get is not None and put is not None and get() is None:
        put(_mujoco_warning)
    try:
        env = gym.make(env_id)
    except Exception as exc:  # noqa: BLE001 - gymnasium raises several error types
        raise MoodError(f"could not create env '{env_id}' ({type(exc).__name__}: {exc}); "
                        "check that gymnasium[mujoco] is installed") from None
    if seed is not None:
        env.action_space.seed(seed)
    return env


def env_facts(env_id: str) -> dict[str, Any]:
    """Dimensions, bounds, termination rule and time limit of an env, as plain data."""
    spec = env_spec(env_id)
    env = make_env(env_id)
    try:
        obs_dim = int(np.prod(env.observation_space.shape))
        low, high = env.action_space.low.astype(np.float32), env.action_space.high.astype(np.float32)
        max_steps = env.spec.max_episode_steps or spec.max_steps
    finally:
        env.close()
    return {
        "env_id": env_id,
        "obs_dim": obs_dim,
        "act_dim": int(low.shape[0]),
        "action_low": low.tolist(),
        "action_high": high.tolist(),
        "termination": [dict(c) for c in spec.termination],
        "max_steps": int(max_steps),
        "state_names": list(spec.state),
        "action_names": list(spec.action),
    }


class RealEnv:
    """A batch of independent gymnasium envs behind the :class:`~mood_cli.envs.rollouts.BatchEnv` protocol.

    Each episode of a batch runs in its own env instance and is stepped only while alive,
    so there is no autoreset to get wrong: a finished env just stops being stepped. The
    instances are the unwrapped envs (gymnasium's checker and order wrappers cost a third of a
    step); the time limit, the one wrapper that changes results, is applied by
    :func:`~mood_cli.envs.rollouts.rollout` at ``max_steps``.
    """

    def __init__(self, env_id: str, num_envs: int = 1) -> None:
        self.env_id = env_id
        self.envs = [make_env(env_id).unwrapped for _ in range(num_envs)]
        facts = env_facts(env_id)
        self.obs_dim, self.act_dim = facts["obs_dim"], facts["act_dim"]
        self.action_low = torch.tensor(facts["action_low"])
        self.action_high = torch.tensor(facts["action_high"])
        self.max_steps = facts["max_steps"]

    def reset(self, n: int, seed: int) -> Tensor:
        while len(self.envs) < n:
            self.envs.append(make_env(self.env_id).unwrapped)
        obs = [self.envs[i].reset(seed=seed + i)[0] for i in range(n)]
        return torch.as_tensor(np.stack(obs), dtype=torch.float32)

    def step(self, idx: Tensor, actions: Tensor) -> StepResult:
        acts = actions.detach().cpu().numpy().astype(np.float64)
        out = [self.envs[i].step(a) for i, a in zip(idx.tolist(), acts, strict=True)]
        obs, rew, term, trunc, _ = zip(*out, strict=True)
        # numpy casts then from_numpy: the same float32 values as torch.as_tensor(dtype=...), a third the cost
        return StepResult(
            obs=torch.from_numpy(np.stack(obs).astype(np.float32)),
            reward=torch.from_numpy(np.asarray(rew, dtype=np.float32)),
            terminated=torch.from_numpy(np.asarray(term, dtype=np.bool_)),
            truncated=torch.from_numpy(np.asarray(trunc, dtype=np.bool_)),
        )

    def close(self) -> None:
        for env in self.envs:
            env.close()
