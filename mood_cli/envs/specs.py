"""Per-env facts mood knows beyond the gymnasium spaces: variable names, termination rules, time limits.

A termination rule is data, not code, so that it can travel inside a world checkpoint::

    [{"dims": [1], "low": -0.2, "high": 0.2}]      # InvertedPendulum-v5: |angle| <= 0.2

An episode terminates when the next state is non-finite or any listed dimension leaves
its [low, high] range (gymnasium's v5 MuJoCo rules).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import torch
from torch import Tensor

from mood_cli.core.errors import MoodError
from mood_cli.envs import grid

__all__ = ["INF", "EnvSpec", "ENV_SPECS", "env_spec", "terminated_by"]


INF = math.inf


@dataclass(frozen=True)
class EnvSpec:
    """What mood knows about an environment beyond its gymnasium spaces."""

    state: tuple[str, ...]
    action: tuple[str, ...]
    termination: tuple[dict[str, Any], ...] = field(default_factory=tuple)
    max_steps: int = 1000
    #: D4RL's reference returns (random, expert) of the -v2 env, for the normalised score
    d4rl_reference: tuple[float, float] | None = None


def _joints(prefix: str, names: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{prefix}{n}" for n in names)


_HOPPER_J = ("thigh", "leg", "foot")


_WALKER_J = ("thigh_right", "leg_right", "foot_right", "thigh_left", "leg_left", "foot_left")


_CHEETAH_J = ("bthigh", "bshin", "bfoot", "fthigh", "fshin", "ffoot")


ENV_SPECS: dict[str, EnvSpec] = {
    "InvertedPendulum-v5": EnvSpec(
        state=("cart_x", "pole_angle", "cart_vel", "pole_angvel"),
        action=("force",),
        termination=({"dims": [1], "low": -0.2, "high": 0.2},),
    ),
    "Hopper-v5": EnvSpec(
        state=("z", "pitch", *_HOPPER_J, "vx", "vz", "vpitch", *_joints("v", _HOPPER_J)),
        action=_joints("a_", _HOPPER_J),
        termination=(
            {"dims": [0], "low": 0.7, "high": INF},
            {"dims": [1], "low": -0.2, "high": 0.2},
            {"dims": list(range(1, 11)), "low": -100.0, "high": 100.0},
        ),
        d4rl_reference=(-20.272305, 3234.3),
    ),
    "Walker2d-v5": EnvSpec(
        state=("z", "pitch", *_WALKER_J, "vx", "vz", "vpitch", *_joints("v", _WALKER_J)),
        action=_joints("a_", _WALKER_J),
        termination=({"dims": [0], "low": 0.8, "high": 2.0}, {"dims": [1], "low": -1.0, "high": 1.0}),
        d4rl_reference=(1.629008, 4592.3),
    ),
    "HalfCheetah-v5": EnvSpec(
        state=("z", "pitch", *_CHEETAH_J, "vx", "vz", "vpitch", *_joints("v", _CHEETAH_J)),
        action=_joints("a_", _CHEETAH_J),
        termination=(),
        d4rl_reference=(-280.178953, 12135.0),
    ),
    grid.GRID_ID: EnvSpec(state=grid.STATE_NAMES, action=grid.ACTION_NAMES, termination=grid.TERMINATION,
                          max_steps=grid.MAX_STEPS),  # terminated at the goal: cell > 223.5
}


def env_spec(env_id: str) -> EnvSpec:
    """The :class:`EnvSpec` of a supported env, or a clear error naming the supported ones."""
    if env_id not in ENV_SPECS:
        raise MoodError(f"unknown env id '{env_id}': mood supports {', '.join(ENV_SPECS)}")
    return ENV_SPECS[env_id]


def terminated_by(rule: list[dict[str, Any]] | tuple[dict[str, Any], ...], next_obs: Tensor) -> Tensor:
    """Apply a termination rule to a batch of next states (B, |s|) -> (B,) bool."""
    done = ~torch.isfinite(next_obs).all(dim=-1)
    for cond in rule:
        x = next_obs[..., list(cond["dims"])]
        done |= ((x < cond["low"]) | (x > cond["high"])).any(dim=-1)
    return done
