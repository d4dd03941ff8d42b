r"""The simulator's answer to "what if": restore a MuJoCo env's state from an observation, step an action.

MuJoCo's dynamics are deterministic, so the true counterfactual of a transition ``(s, a, s', r)`` under an
alternative action ``a*`` is one step of the simulator from ``s`` with ``a*``. Any MuJoCo env whose
observation is exactly ``(qpos[k:], qvel)`` (:func:`~mood_cli.envs.layout.observation_layout` finds ``k`` by
matching values) holds the whole physics state except the ``k`` leading root coordinates:

- ``InvertedPendulum-v5``: ``obs = (qpos, qvel)`` (2 + 2): restored exactly;
- ``Hopper-v5``, ``Walker2d-v5``, ``HalfCheetah-v5``: ``obs = (qpos[1:], qvel)``; ``Swimmer-v5``:
  ``(qpos[2:], qvel)``. The left-out root coordinates are set to 0: nothing in the dynamics depends on
  them (the floor is uniform), and a reward's forward velocity is the step's own x displacement over
  ``dt``, which the env computes from the restored state. Hopper's and Walker2d's observations clip every
  velocity to [-10, 10] (``VELOCITY_CLIPS``); a row with a velocity at the clip cannot be restored (the
  true velocity is unknown) and is flagged, not simulated.

An observation with anything else in it (Ant's contact forces, sines and cosines of angles) cannot be
restored, and ``--truth`` refuses it.

Before trusting a restored state, :func:`check_restoration` steps the *factual* action from it and
compares the result with the data's ``s'`` and ``r``, in float64 before any float32 cast: a row is
trusted when every entry agrees to :math:`|x_{sim} - x_{rec}| \le 10^{-6} \max(1, |x_{rec}|)`. The scale
is the recorded float32 value's own rounding (up to :math:`6 \cdot 10^{-8} |x|`) plus the float32 rounding
of the restored ``s``, carried through one step; on 3,000 random rows of InvertedPendulum and Hopper data the
largest scaled error was 7e-7 and 9e-7 (an absolute 1e-6 fails 0.1% of InvertedPendulum's rows, whose
velocities reach 10). Every restored state starts from ``mj_resetData`` so each row's answer does not depend on the
rows simulated before it.

Example:
    >>> sim = Simulator("InvertedPendulum-v5")
    >>> s2, r, ok = sim.step(np.zeros((1, 4)), np.zeros((1, 1)))
    >>> s2.shape, r.tolist(), ok.tolist()
    ((1, 4), [1.0], [True])
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from mood_cli.core.errors import MoodError
from mood_cli.envs.layout import observation_layout
from mood_cli.envs.real import make_env

__all__ = ["Layout", "VELOCITY_CLIPS", "RESTORE_TOL", "Simulator", "restorable", "check_restoration"]

#: The restoration check's tolerance on ``|simulated - recorded| / max(1, |recorded|)`` per entry of s' and r.
RESTORE_TOL = 1e-6


@dataclass(frozen=True)
class Layout:
    """How an observation maps onto ``(qpos, qvel)``: ``qpos[skip:]`` then ``qvel``, velocities clipped."""

    skip: int  # leading qpos entries the observation omits (the root x), set to 0 on restore
    velocity_clip: float | None = None


#: Envs (by the name before the version) whose observation clips every velocity: gymnasium's
#: Hopper and Walker2d observe ``np.clip(qvel, -10, 10)``, which no value-matching can tell from a run
#: that never reached the clip.
VELOCITY_CLIPS: dict[str, float] = {"Hopper": 10.0, "Walker2d": 10.0}


def restorable(env_id: str | None, env=None) -> Layout:
    """The layout of an env whose state can be restored from its observation, or a clear error.

    ``env`` is the env itself, if already made (it is stepped a few times to find the layout).
    """
    why = "its observation is not (qpos[k:], qvel) of a MuJoCo model"
    if env_id and "Grid" in env_id:
        why += "; on the grid use `mood grid-counterfactual`"
    layout = None
    if env_id:
        env = env if env is not None else make_env(env_id)
        layout = observation_layout(env)
    if layout is None or layout.extras:
        raise MoodError(f"--truth cannot restore the simulator state of {env_id or 'an unnamed env'} from its "
                        f"observations: {why}; drop --truth")
    return Layout(skip=layout.excluded, velocity_clip=VELOCITY_CLIPS.get(env_id.split("-")[0].split(":")[-1]))


class Simulator:
    """One unwrapped env that answers ``step(s, a)`` for a batch of observations, row by row, in float64."""

    def __init__(self, env_id: str) -> None:
        env = make_env(env_id)
        self.layout = restorable(env_id, env)
        self.env = env.unwrapped
        self.env.reset(seed=0)
        self.model, self.data = self.env.model, self.env.data
        nq, nv = self.model.nq, self.model.nv
        self.obs_dim = nq - self.layout.skip + nv

    def clipped(self, s: np.ndarray) -> np.ndarray:
        """(B,) bool: a velocity of the observation sits at the clip, so the state is not known."""
        clip = self.layout.velocity_clip
        if clip is None:
            return np.zeros(len(s), dtype=bool)
        vel = np.asarray(s, np.float64)[:, self.model.nq - self.layout.skip:]
        return (np.abs(vel) >= clip * (1 - 1e-7)).any(1)

    def restore(self, obs: np.ndarray) -> None:
        """Set the physics state from one observation (root x = 0), from a freshly reset ``MjData``."""
        nq, skip = self.model.nq, self.layout.skip
        mujoco.mj_resetData(self.model, self.data)
        qpos = np.zeros(nq)
        qpos[skip:] = obs[:nq - skip]
        self.env.set_state(qpos, np.asarray(obs[nq - skip:], np.float64))

    def step(self, s: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(s', r, ok)`` for every row: the env's own step from the restored ``s`` with action ``a``.

        ``ok`` is False where ``s`` cannot be restored (a clipped velocity); those rows are NaN.
        """
        s, a = np.asarray(s, np.float64), np.asarray(a, np.float64)
        if s.ndim != 2 or s.shape[1] != self.obs_dim:
            raise MoodError(f"observations of shape {s.shape} do not match the env's {self.obs_dim} dimensions")
        ok = ~self.clipped(s) & np.isfinite(s).all(1) & np.isfinite(a).all(1)
        nxt = np.full_like(s, np.nan)
        rew = np.full(len(s), np.nan)
        for i in np.flatnonzero(ok):
            self.restore(s[i])
            obs, r, *_ = self.env.step(a[i])
            nxt[i], rew[i] = obs, r
        return nxt, rew, ok

    def close(self) -> None:
        self.env.close()


def check_restoration(sim: Simulator, s: np.ndarray, a: np.ndarray, s_next: np.ndarray, r: np.ndarray,
                      tol: float = RESTORE_TOL) -> tuple[np.ndarray, np.ndarray]:
    """``(ok, error)``: step the factual action from each restored ``s``; ``error`` is the largest
    ``|simulated - recorded| / max(1, |recorded|)`` over ``s'`` and ``r`` (inf where the state cannot be
    restored), ``ok`` where it is at most ``tol``."""
    nxt, rew, restorable_rows = sim.step(s, a)
    s_next, r = np.asarray(s_next, np.float64), np.asarray(r, np.float64)
    err = np.maximum((np.abs(nxt - s_next) / np.maximum(1.0, np.abs(s_next))).max(1),
                     np.abs(rew - r) / np.maximum(1.0, np.abs(r)))
    err = np.where(restorable_rows & np.isfinite(err), err, np.inf)
    return err <= tol, err
