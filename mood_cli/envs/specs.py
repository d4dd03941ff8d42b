"""Per-env facts mood knows beyond the gymnasium spaces: variable names, termination rules, time limits.

A termination rule is data, not code, so that it can travel inside a world checkpoint::

    [{"dims": [1], "low": -0.2, "high": 0.2}]      # InvertedPendulum-v5: |angle| <= 0.2

An episode terminates when the next state is non-finite or any listed dimension leaves
its [low, high] range (gymnasium's v5 MuJoCo rules).

An env outside the built-in table :data:`ENV_SPECS` can be described by an env spec YAML file
(:func:`load_env_spec`), every key optional::

    env: my_envs:Toy-v0                        # the env it describes (checked when given)
    state: [x, v]                              # observation names, in order
    action: [force]
    termination: [{dims: [x], low: -2.0, high: 2.0}]   # dims by index or state name; [] = never
    max_steps: 200                             # used where the env registers no time limit
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from torch import Tensor, nn

from mood_cli.core.errors import MoodError
from mood_cli.core.yaml_files import read_yaml
from mood_cli.envs import grid

__all__ = ["INF", "EnvSpec", "ENV_SPECS", "env_spec", "builtin_spec", "UserEnvSpec", "load_env_spec",
           "identifiers", "TerminationRule"]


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
    """The :class:`EnvSpec` of a built-in env, or a clear error naming the built-in ones."""
    spec = builtin_spec(env_id)
    if spec is None:
        raise MoodError(f"'{env_id}' is not in mood's built-in table ({', '.join(ENV_SPECS)}): describe it "
                        "with --env-spec FILE or let mood read its facts from the env")
    return spec


def builtin_spec(env_id: str) -> EnvSpec | None:
    """The built-in :class:`EnvSpec` of ``env_id`` (also under ``module:`` prefixes), else ``None``."""
    return ENV_SPECS.get(env_id.rsplit(":", 1)[-1])


@dataclass(frozen=True)
class UserEnvSpec:
    """An env spec YAML file's contents; ``None`` where the file leaves a fact to the env or the data."""

    source: str
    env: str | None = None
    state: tuple[str, ...] | None = None
    action: tuple[str, ...] | None = None
    termination: tuple[dict[str, Any], ...] | None = None
    max_steps: int | None = None

    def rule(self, state_names: list[str]) -> list[dict[str, Any]] | None:
        """The termination rule with every dimension as an index into ``state_names``."""
        if self.termination is None:
            return None
        out = []
        for i, cond in enumerate(self.termination):
            dims = []
            for d in cond["dims"]:
                if isinstance(d, str) and d not in state_names:
                    raise MoodError(f"env spec {self.source}: termination[{i}] names '{d}', which is not a state "
                                    f"variable ({', '.join(state_names)})")
                k = state_names.index(d) if isinstance(d, str) else d
                if not 0 <= k < len(state_names):
                    raise MoodError(f"env spec {self.source}: termination[{i}] dimension {d} is outside the "
                                    f"{len(state_names)} observation dimensions")
                dims.append(k)
            out.append({"dims": dims, "low": cond["low"], "high": cond["high"]})
        return out


_SPEC_KEYS = ("env", "description", "state", "action", "termination", "max_steps")


def _spec_names(raw: dict[str, Any], key: str, source: str) -> tuple[str, ...] | None:
    names = raw.get(key)
    if names is None:
        return None
    if not isinstance(names, list) or not all(isinstance(n, str) and _IDENT.match(n) for n in names):
        raise MoodError(f"env spec {source}: '{key}' must be a list of identifiers (letters, digits, _)")
    if len(set(names)) != len(names):
        raise MoodError(f"env spec {source}: '{key}' names a variable twice: names must be unique")
    return tuple(names)


def _spec_rule(raw: Any, source: str) -> tuple[dict[str, Any], ...] | None:
    if raw is None:
        return None
    if not isinstance(raw, list):
        raise MoodError(f"env spec {source}: 'termination' must be a list of {{dims, low, high}} ranges ([] = never)")
    out = []
    for i, cond in enumerate(raw):
        if not isinstance(cond, dict) or set(cond) != {"dims", "low", "high"}:
            raise MoodError(f"env spec {source}: termination[{i}] must have exactly the keys dims, low, high")
        dims, lo, hi = cond["dims"], cond["low"], cond["high"]
        if not isinstance(dims, list) or not dims or not all(isinstance(d, int | str) for d in dims):
            raise MoodError(f"env spec {source}: termination[{i}].dims must be a non-empty list of indices or names")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in (lo, hi)) or not lo <= hi:
            raise MoodError(f"env spec {source}: termination[{i}] needs numbers low <= high (.inf for no bound)")
        out.append({"dims": list(dims), "low": float(lo), "high": float(hi)})
    return tuple(out)


def load_env_spec(path: str | Path) -> UserEnvSpec:
    """Read an env spec YAML file with ``yaml.safe_load`` and validate every key (one-line errors)."""
    path = Path(path)
    if not path.is_file():
        raise MoodError(f"env spec {path} does not exist: pass a YAML file (see docs/environments.md)")
    raw = read_yaml(path, "env spec")
    src = str(path)
    if not isinstance(raw, dict):
        raise MoodError(f"env spec {src}: the file must be a YAML mapping with keys among {', '.join(_SPEC_KEYS)}")
    extra = sorted(set(map(str, raw)) - set(_SPEC_KEYS))
    if extra:
        raise MoodError(f"env spec {src}: unknown key(s) {', '.join(extra)}: allowed are {', '.join(_SPEC_KEYS)}")
    steps = raw.get("max_steps")
    if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or steps < 1):
        raise MoodError(f"env spec {src}: max_steps must be a positive integer, got {steps!r}")
    env = raw.get("env")
    if env is not None and not isinstance(env, str):
        raise MoodError(f"env spec {src}: env must be an env id string")
    return UserEnvSpec(src, env, _spec_names(raw, "state", src), _spec_names(raw, "action", src),
                       _spec_rule(raw.get("termination"), src), steps)


_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def identifiers(names: list[str], prefix: str) -> list[str]:
    """``names`` made into unique graph variable names: non-identifier characters become ``_``."""
    out: list[str] = []
    for i, n in enumerate(names):
        n = re.sub(r"\W", "_", n) or f"{prefix}{i}"
        n = n if _IDENT.match(n) and n != "reward" and not n.startswith("next_") else f"{prefix}_{n}"
        out.append(n if n not in out else f"{n}_{i}")
    return out


class TerminationRule(nn.Module):
    r"""A termination rule as one gather and two comparisons per batch of next states (B, |s|) -> (B,) bool.

    .. math:: \text{done} = \neg \textstyle\bigwedge_j \text{isfinite}(s'_j) \;\vee\;
              \bigvee_k \big(s'_{d_k} < \text{low}_k \vee s'_{d_k} > \text{high}_k\big)

    over every (dimension, range) pair ``k`` of the rule's conditions. The bounds are float32 numbers
    (non-persistent buffers: they move with the world, not into its state dict).
    """

    def __init__(self, rule: list[dict[str, Any]] | tuple[dict[str, Any], ...]) -> None:
        super().__init__()
        pairs = [(int(d), float(c["low"]), float(c["high"])) for c in rule for d in c["dims"]]
        dims, low, high = zip(*pairs, strict=True) if pairs else ((), (), ())
        self.register_buffer("dims", torch.tensor(dims, dtype=torch.long), persistent=False)
        self.register_buffer("low", torch.tensor(low, dtype=torch.float32), persistent=False)
        self.register_buffer("high", torch.tensor(high, dtype=torch.float32), persistent=False)

    def forward(self, next_obs: Tensor) -> Tensor:
        done = ~torch.isfinite(next_obs).all(dim=-1)
        if self.dims.numel():
            x = next_obs.index_select(-1, self.dims)
            low, high = self.low.to(next_obs.dtype), self.high.to(next_obs.dtype)
            done |= ((x < low) | (x > high)).any(dim=-1)
        return done
