"""The real environments: ``gymnasium.make`` with clear errors, an env's facts as data, and a batch of envs.

An env id is any gymnasium id whose observation and action spaces are 1-D :class:`gymnasium.spaces.Box`
vectors with finite action bounds, MuJoCo or not, or a user's own env as ``module:EnvId`` (gymnasium's
syntax: ``module`` is imported first, so its ``gymnasium.register`` calls run; the working directory is
on the import path for that import). ``--env-module MODULE --env EnvId`` is the same id, ``MODULE:EnvId``, and
that form is what data sets and checkpoints record.

A module is imported only when the user names it (:func:`name_env_module`): on the command line
(``--env MODULE:EnvId``, ``--env-module MODULE``) or in the env spec they pass. A data set, checkpoint or
Minari folder that records ``MODULE:EnvId`` is a file that may come from anyone, and importing runs the
module's code: such an id is refused with one error line saying which module it wants and how to allow it
(``--env-module MODULE``), before anything is written.

The facts of an env (:func:`env_facts`): dimensions, action bounds and the time limit come from the
env; variable names and the termination rule from mood's built-in table, else from an env spec YAML
(``--env-spec``), else names from the MuJoCo model (:mod:`mood_cli.envs.layout`) or ``s0, s1, ...``
and no known rule (``termination`` is ``None``: ``fit-mapper`` learns one from the data).
"""

from __future__ import annotations

import copy
import functools
import importlib
import os
import sys
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import torch
from torch import Tensor

from mood_cli.core.errors import MoodError
from mood_cli.envs.layout import observation_layout
from mood_cli.envs.rollouts import StepResult
from mood_cli.envs.specs import builtin_spec, identifiers, load_env_spec

__all__ = ["KNOWN_MUJOCO_WARNINGS", "SUPPORTED", "canonical_env_id", "check_env_id", "resolve_env", "make_env",
           "env_facts", "RealEnv", "name_env_module", "import_named_module"]

SUPPORTED = ("mood supports any gymnasium env whose observation and action spaces are 1-D Box vectors (e.g. "
             "InvertedPendulum-v5, Swimmer-v5, Ant-v5, Pendulum-v1, mood/Grid15x15-v0) and your own as "
             "module:EnvId or --env-module MODULE --env EnvId")

#: MuJoCo warnings that say nothing to a mood user: gymnasium's own half_cheetah.xml uses the
#: ``settotalmass`` attribute that MuJoCo 4 deprecates, once per env instance.
KNOWN_MUJOCO_WARNINGS = ("compiler attribute 'settotalmass' is deprecated",)


def _mujoco_warning(message: str) -> None:
    """MuJoCo's warnings on stderr, less the known ones, and no ``MUJOCO_LOG.TXT`` in the cwd."""
    if not any(known in message for known in KNOWN_MUJOCO_WARNINGS):
        print(f"MuJoCo warning: {message}", file=sys.stderr)


#: the env modules the user named in this process (:func:`name_env_module`): the only ones mood imports
_NAMED_MODULES: set[str] = set()


def name_env_module(module: str) -> None:
    """Record that the user named ``module`` (``--env MODULE:EnvId``, ``--env-module MODULE``, their env spec),
    so that :func:`check_env_id` may import it."""
    _NAMED_MODULES.add(module)


def import_named_module(module: str, source: str = "--env-module") -> None:
    """``--env-module MODULE`` alone: the user names ``module`` and it is imported now (its registrations run)."""
    name_env_module(module)
    _import_env_module(module, module, source)


def _import_env_module(module: str, env_id: str, source: str) -> None:
    """Import the module that registers ``env_id``, if the user named it (the working directory is on the
    import path for that import only)."""
    if module not in _NAMED_MODULES:
        raise MoodError(f"{source} names the env '{env_id}', whose module '{module}' mood would have to import, and "
                        f"importing runs its code: mood imports only a module you name; if you trust it, pass "
                        f"--env-module {module}")
    cwd = os.getcwd()
    added = cwd not in sys.path
    if added:
        sys.path.append(cwd)
    try:
        importlib.import_module(module)
    except Exception as exc:  # noqa: BLE001 - a user's module can raise anything on import
        raise MoodError(f"could not import module '{module}' for env '{env_id}' ({type(exc).__name__}: "
                        f"{str(exc)[:120]}): fix the module or put it on PYTHONPATH; {SUPPORTED}") from None
    finally:
        if added and cwd in sys.path:
            sys.path.remove(cwd)


def canonical_env_id(env: str, env_module: str | None = None) -> str:
    """``MODULE:EnvId`` for ``--env-module MODULE --env EnvId``; any other id unchanged. The user gave both,
    so the module is theirs to import (:func:`name_env_module`)."""
    if env_module and ":" not in env:
        env = f"{env_module}:{env}"
    elif env_module:
        raise MoodError(f"--env {env} already names its module: drop --env-module {env_module}")
    module = env.rpartition(":")[0]
    if module:
        name_env_module(module)
    return env


def check_env_id(env_id: str, source: str = "the input") -> str:
    """Import an id's module (``module:EnvId``, if the user named it) and check that gymnasium registers the
    env; returns its name. ``source`` names where the id came from, for the error line."""
    module, _, name = env_id.rpartition(":")
    if module:
        _import_env_module(module, env_id, source)
    if name not in gym.registry:
        raise MoodError(f"unknown env id '{env_id}': {SUPPORTED}")
    return name


def resolve_env(data_env_id: str | None, cli_env: str | None, env_module: str | None = None,
                source: str = "the data set") -> str:
    """The env of a stage: the one its input names, else ``--env`` (with ``--env-module``), checked.

    Both given must agree (``--env`` may add the module prefix); neither is a :class:`MoodError`.
    ``--env-module`` alone names the module the input's id needs (and imports it).
    """
    if env_module and not cli_env:
        import_named_module(env_module, source)
    cli = canonical_env_id(cli_env, env_module) if cli_env else None
    if cli and data_env_id and cli.rpartition(":")[2] != data_env_id.rpartition(":")[2]:
        raise MoodError(f"{source} was collected on {data_env_id} but --env says {cli}: drop --env, or pass "
                        "the data of that env")
    env_id = cli or data_env_id
    if not env_id:
        raise MoodError(f"{source} names no env: pass --env ENV (the gymnasium id it was collected on, or "
                        "module:EnvId for your own), or stamp it once with `mood split --env ENV`")
    check_env_id(env_id, source)
    return env_id


def make_env(env_id: str, seed: int | None = None) -> gym.Env:
    """``gymnasium.make`` with one clear error line for an unknown or broken id.

    MuJoCo's default warning handler prints every warning and appends it to ``MUJOCO_LOG.TXT`` in
    the working directory; unless the caller installed a handler of their own, mood routes them
    through :func:`_mujoco_warning` instead.
    """
    name = check_env_id(env_id)
    # MuJoCo deprecates mju_user_warning for mju_setLogHandler: where a binding has dropped it, skip.
    get, put = getattr(mujoco, "get_mju_user_warning", None), getattr(mujoco, "set_mju_user_warning", None)
    if get is not None and put is not None and get() is None:
        put(_mujoco_warning)
    try:
        env = gym.make(name)
    except Exception as exc:  # noqa: BLE001 - gymnasium raises several error types
        raise MoodError(f"could not create env '{env_id}' ({type(exc).__name__}: {str(exc)[:160]}): check "
                        "that the env's dependencies (e.g. gymnasium[mujoco]) are installed") from None
    if seed is not None:
        env.action_space.seed(seed)
    return env


def _box_spaces(env: gym.Env, env_id: str) -> tuple[int, np.ndarray, np.ndarray]:
    """(obs_dim, action low, action high) of an env with 1-D Box spaces and finite action bounds."""
    for what, space in (("observation", env.observation_space), ("action", env.action_space)):
        if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
            raise MoodError(f"{env_id} has a {type(space).__name__}{getattr(space, 'shape', '') or ''} {what} space: "
                            f"{SUPPORTED}; wrap the env (e.g. gymnasium.wrappers.FlattenObservation) to use it")
    low, high = env.action_space.low.astype(np.float32), env.action_space.high.astype(np.float32)
    if not (np.isfinite(low).all() and np.isfinite(high).all()):
        raise MoodError(f"{env_id}'s action space is unbounded: mood's policies act within finite bounds; "
                        "wrap the env with gymnasium.wrappers.ClipAction or give its Box finite low/high")
    return int(env.observation_space.shape[0]), low, high


def env_facts(env_id: str, spec_file: str | None = None) -> dict[str, Any]:
    """Dimensions, bounds, names, termination rule and time limit of an env, as plain data.

    ``termination`` is ``None`` when neither the built-in table nor ``spec_file`` gives a rule;
    ``termination_source`` says where the rule came from.
    """
    stamp = os.stat(spec_file).st_mtime_ns if spec_file and os.path.isfile(spec_file) else None
    return copy.deepcopy(_facts(env_id, spec_file, stamp))


@functools.lru_cache(maxsize=64)
def _facts(env_id: str, spec_file: str | None, stamp: int | None) -> dict[str, Any]:
    """:func:`env_facts`, cached per env id and env spec file version (``stamp``: its mtime)."""
    spec, user = builtin_spec(env_id), load_env_spec(spec_file) if spec_file else None
    if spec is not None and user is not None:
        raise MoodError(f"{env_id} is in mood's built-in table, which gives its names and termination rule: "
                        f"drop --env-spec (it describes envs outside the table)")
    if user is not None and user.env and user.env.rpartition(":")[2] != env_id.rpartition(":")[2]:
        raise MoodError(f"env spec {spec_file} describes {user.env}, not {env_id}: pass the spec of this env")
    env = make_env(env_id)
    try:
        obs_dim, low, high = _box_spaces(env, env_id)
        registered = env.spec.max_episode_steps if env.spec is not None else None
        layout = observation_layout(env) if spec is None else None
    finally:
        env.close()
    state, action = _names(env_id, spec, user, layout, obs_dim, len(low))
    if spec is not None:
        rule, source = [dict(c) for c in spec.termination], "built-in"
    elif user is not None and user.termination is not None:
        rule, source = user.rule(state), f"env spec {spec_file}"
    else:
        rule, source = None, "unknown"
    default = spec.max_steps if spec is not None else (user.max_steps if user and user.max_steps else 1000)
    return {
        "env_id": env_id,
        "obs_dim": obs_dim,
        "act_dim": int(low.shape[0]),
        "action_low": low.tolist(),
        "action_high": high.tolist(),
        "termination": rule,
        "termination_source": source,
        "max_steps": int(registered or default),
        "state_names": state,
        "action_names": action,
    }


def _names(env_id: str, spec: Any, user: Any, layout: Any, n: int, m: int) -> tuple[list[str], list[str]]:
    """Variable names: the built-in table's, the env spec's, the MuJoCo model's, else s0.. / a0.."""
    out = []
    for key, size, prefix in (("state", n, "s"), ("action", m, "a")):
        given = getattr(spec, key) if spec is not None else getattr(user, key, None)
        if given is not None and len(given) != size:
            raise MoodError(f"env spec {user.source if user else env_id} names {len(given)} {key} variables but "
                            f"{env_id} has {size}: list one name per dimension")
        if given is None and layout is not None:
            given = layout.state_names if key == "state" else layout.action_names
        out.append(identifiers(list(given), prefix) if given else [f"{prefix}{i}" for i in range(size)])
    return out[0], out[1]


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

    def reset_arrays(self, n: int, seed: int) -> np.ndarray:
        """:meth:`reset` as a float32 numpy array (what :func:`~mood_cli.envs.rollouts.rollout_arrays` steps)."""
        while len(self.envs) < n:
            self.envs.append(make_env(self.env_id).unwrapped)
        return np.array([self.envs[i].reset(seed=seed + i)[0] for i in range(n)], dtype=np.float32)

    def step_arrays(self, idx: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        """:meth:`step` on numpy arrays: ``(obs, reward, terminated, truncated)``, float32 and bool."""
        acts = np.asarray(actions, dtype=np.float64)
        out = [self.envs[i].step(a) for i, a in zip(idx.tolist(), acts, strict=True)]
        obs, rew, term, trunc, _ = zip(*out, strict=True)
        # float32 casts in numpy: the same values as torch.as_tensor(dtype=torch.float32), a third the cost
        return (np.array(obs, dtype=np.float32), np.asarray(rew, dtype=np.float32),
                np.asarray(term, dtype=np.bool_), np.asarray(trunc, dtype=np.bool_))

    def reset(self, n: int, seed: int) -> Tensor:
        return torch.from_numpy(self.reset_arrays(n, seed))

    def step(self, idx: Tensor, actions: Tensor) -> StepResult:
        obs, rew, term, trunc = self.step_arrays(idx.cpu().numpy(), actions.detach().cpu().numpy())
        return StepResult(obs=torch.from_numpy(obs), reward=torch.from_numpy(rew),
                          terminated=torch.from_numpy(term), truncated=torch.from_numpy(trunc))

    def close(self) -> None:
        for env in self.envs:
            env.close()
