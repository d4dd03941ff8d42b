"""Where each MuJoCo coordinate sits in a gymnasium env's observation, found by matching values.

gymnasium's MuJoCo envs observe ``qpos[k:]`` (the first ``k`` root coordinates left out, e.g. the
x position of a runner), then ``qvel``, then optionally per-body or per-dof arrays of ``MjData``
(Ant's clipped ``cfrc_ext``, Humanoid's ``cinert``, ``cvel``, ``qfrc_actuator``, ``cfrc_ext``).
:func:`observation_layout` steps the env a few times with seeded random actions and accepts a
layout only when the observation equals, value for value, that concatenation:

.. math:: o = [\\,q_{k:}, \\; \\dot q, \\; e_1, \\dots, e_p\\,]

Joint coordinates per type: a free joint has 7 qpos (x, y, z, then the orientation quaternion
qw, qx, qy, qz) and 6 qvel (linear vx, vy, vz, then angular wx, wy, wz); a ball joint 4 qpos
(the quaternion) and 3 qvel (angular); a hinge or slide joint 1 and 1. An env whose observation is
anything else (sines and cosines of angles, fingertip positions) has no layout (``None``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["JOINT_TYPES", "ObservationLayout", "observation_layout", "joint_coordinates"]

#: mujoco's mjtJoint: free 0, ball 1, slide 2, hinge 3
JOINT_TYPES = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
_QPOS = {"free": ("x", "y", "z", "qw", "qx", "qy", "qz"), "ball": ("qw", "qx", "qy", "qz")}
_QVEL = {"free": ("vx", "vy", "vz", "wx", "wy", "wz"), "ball": ("wx", "wy", "wz")}
#: MjData arrays an env may append to its observation: (attribute, rows per body or per dof)
_EXTRAS = (("contact_forces", "body"), ("cinert", "body"), ("cvel", "body"), ("qfrc_actuator", "dof"),
           ("cfrc_ext", "body"))


@dataclass(frozen=True)
class ObservationLayout:
    """The observation as ``qpos[excluded:]``, ``qvel``, then named extra segments."""

    excluded: int
    state_names: tuple[str, ...]
    action_names: tuple[str, ...]
    extras: tuple[tuple[str, int], ...]  # (segment label, length) after qvel
    owners: tuple[tuple[str, int], ...] = ()  # per extra variable: ("body", body id) or ("dof", dof id)

    def qpos_index(self, adr: int) -> int | None:
        """Observation index of ``qpos[adr]`` (``None``: not observed)."""
        return adr - self.excluded if adr >= self.excluded else None

    def qvel_index(self, nq: int, adr: int) -> int:
        """Observation index of ``qvel[adr]``."""
        return nq - self.excluded + adr


def _name(model: Any, obj: Any, i: int, fallback: str) -> str:
    import mujoco

    return mujoco.mj_id2name(model, obj, i) or f"{fallback}{i}"


def joint_coordinates(model: Any) -> tuple[list[str], list[str]]:
    """Names of every qpos and every qvel coordinate, from the joint names and types."""
    import mujoco

    qpos, qvel = [""] * model.nq, [""] * model.nv
    for j in range(model.njnt):
        name, kind = _name(model, mujoco.mjtObj.mjOBJ_JOINT, j, "joint"), JOINT_TYPES[int(model.jnt_type[j])]
        p, d = int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
        for k, c in enumerate(_QPOS.get(kind, ("",))):
            qpos[p + k] = f"{name}_{c}" if c else name
        for k, c in enumerate(_QVEL.get(kind, ("",))):
            qvel[d + k] = f"{name}_{c}" if c else f"v_{name}"
    return qpos, qvel


def _candidates(env: Any, model: Any, data: Any, dof_names: list[str]) -> list[tuple[str, np.ndarray, list[str],
                                                                                   list[tuple[str, int]]]]:
    """(label, flat values, names, owners) of every MjData array (and slice) that may follow qvel."""
    import mujoco

    bodies = [_name(model, mujoco.mjtObj.mjOBJ_BODY, b, "body") for b in range(model.nbody)]
    out = []
    for attr, per in _EXTRAS:
        arr = getattr(env, attr, None) if attr == "contact_forces" else getattr(data, attr, None)
        if arr is None:
            continue
        arr = np.asarray(arr)
        label = "cfrc_ext" if attr == "contact_forces" else attr
        rows = bodies if per == "body" else dof_names
        for s in (1, 0) if per == "body" else (6, 0):
            if s >= len(arr):
                continue
            width = arr[s:].reshape(len(arr) - s, -1).shape[1]
            names = [f"{label}_{rows[i]}" + (f"_{k}" if width > 1 else "") for i in range(s, len(arr))
                     for k in range(width)]
            owners = [(per, i) for i in range(s, len(arr)) for _ in range(width)]
            out.append((f"{label}[{s}:]", arr[s:].reshape(-1), names, owners))
    return out


def _close(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal values, also where the env clips them (Hopper and Walker2d observe qvel clipped to [-10, 10])."""
    return a.shape == b.shape and any(bool(np.allclose(a, c, rtol=1e-5, atol=1e-6)) for c in (b, np.clip(b, -10, 10)))


def observation_layout(env: Any, steps: int = 5, seed: int = 0) -> ObservationLayout | None:
    """The layout of ``env``'s observation (a gymnasium MuJoCo env), or ``None`` if it is not one."""
    import mujoco

    u = env.unwrapped
    model, data = getattr(u, "model", None), getattr(u, "data", None)
    if not isinstance(model, mujoco.MjModel):
        return None
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(steps):
        obs, *_ = env.step(env.action_space.sample())
    obs = np.asarray(obs, dtype=np.float64).reshape(-1)
    qpos, qvel = joint_coordinates(model)
    for k in range(model.nq + 1):
        head = np.concatenate([data.qpos[k:], data.qvel])
        if _close(obs[:len(head)], head):
            rest = _match_extras(obs[len(head):], _candidates(u, model, data, qvel))
            if rest is not None:
                names = [*qpos[k:], *qvel, *(n for c in rest for n in c[2])]
                acts = [f"a_{n}" if (n := mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i)) else f"a{i}"
                        for i in range(model.nu)]
                return ObservationLayout(k, tuple(names), tuple(acts), tuple((c[0], len(c[1])) for c in rest),
                                         tuple(o for c in rest for o in c[3]))
    return None


def _match_extras(tail: np.ndarray, cands: list[tuple], pos: int = 0) -> list[tuple] | None:
    """Segments of ``cands`` that, in some order, tile ``tail[pos:]`` exactly (depth-first, first tiling)."""
    if pos == len(tail):
        return []
    for c in cands:
        if len(c[1]) and _close(tail[pos:pos + len(c[1])], c[1]):
            rest = _match_extras(tail, cands, pos + len(c[1]))
            if rest is not None:
                return [c, *rest]
    return None
