"""Transition data sets: the HDF5 format, validation, and episode / state-range splits.

A data set is a flat, step-aligned table of transitions ``(s, a, r, s')`` in the
D4RL layout, one row per environment step::

    observations       (N, |s|) float32   s_t
    actions            (N, |a|) float32   a_t
    rewards            (N,)     float32   r_t = r(s_t, a_t)
    next_observations  (N, |s|) float32   s_{t+1} (the true final observation on the last step)
    terminals          (N,)     bool      the env's termination rule fired at t+1
    timeouts           (N,)     bool      the episode was truncated at t+1 (time limit)
    episode_index      (N,)     int64     index of the collecting policy's episode
    episode_return     (N,)     float32   undiscounted return of that episode
    step_index         (N,)     int64     t, the step's position in its episode (0 = a start state)

File attributes hold the env id, the seed, the versions and a JSON provenance record.
D4RL files without ``episode_index`` are accepted: episodes are cut on ``terminals | timeouts``.

A Minari data set folder (``DATASET/`` or ``DATASET/data/`` holding ``main_data.hdf5`` and
``metadata.json``) is read as well: episode ``i``'s group holds ``observations`` with
``T + 1`` rows, so ``s_t = observations[t]`` and ``s_{t+1} = observations[t + 1]``, and its
``terminations`` / ``truncations`` become ``terminals`` / ``timeouts``; the env id comes from
the metadata's ``env_spec``. Only h5py is needed, not the ``minari`` package.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from mood_cli.core.artifacts import atomic_write
from mood_cli.core.errors import MoodError

__all__ = ["TransitionData", "load_dataset", "save_dataset", "KEYS"]

KEYS = ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts")
COLUMNS = (*KEYS, "episode_index", "episode_return", "step_index")


@dataclass
class TransitionData:
    """A step-aligned table of transitions with per-row episode index and return."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    next_observations: np.ndarray
    terminals: np.ndarray
    timeouts: np.ndarray
    episode_index: np.ndarray
    episode_return: np.ndarray
    step_index: np.ndarray
    attrs: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.rewards.shape[0])

    @property
    def obs_dim(self) -> int:
        return int(self.observations.shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.actions.shape[1])

    @property
    def env_id(self) -> str | None:
        return self.attrs.get("env_id")

    def episode_starts(self) -> np.ndarray:
        """The observations at step 0 of an episode (the start-state distribution)."""
        return self.observations[self.step_index == 0]

    def episode_returns(self) -> np.ndarray:
        """One return per episode."""
        _, first = np.unique(self.episode_index, return_index=True)
        return self.episode_return[np.sort(first)]

    def top_return(self, fraction: float = 0.1) -> float:
        """Mean return of the best ``fraction`` of episodes (the paper's 'top 10%' line)."""
        r = np.sort(self.episode_returns())[::-1]
        k = max(1, int(round(fraction * len(r))))
        return float(r[:k].mean())

    def select(self, rows: np.ndarray) -> TransitionData:
        """A new data set holding the given rows (a boolean mask or integer indices)."""
        return TransitionData(
            **{k: getattr(self, k)[rows] for k in COLUMNS},
            attrs=dict(self.attrs),
        )

    def tuples(self) -> np.ndarray:
        """The flow's input ``x = (s, a, s', r)`` as an (N, 2|s|+|a|+1) float32 array."""
        return np.concatenate(
            [self.observations, self.actions, self.next_observations, self.rewards[:, None]], axis=1
        ).astype(np.float32)


def save_dataset(data: TransitionData, path: str | Path) -> Path:
    """Write a data set atomically (float32 arrays, gzip-free for fast reads)."""
    with atomic_write(path) as tmp, h5py.File(tmp, "w") as f:
        for k in ("observations", "actions", "next_observations"):
            f.create_dataset(k, data=np.asarray(getattr(data, k), dtype=np.float32))
        f.create_dataset("rewards", data=np.asarray(data.rewards, dtype=np.float32))
        f.create_dataset("terminals", data=np.asarray(data.terminals, dtype=bool))
        f.create_dataset("timeouts", data=np.asarray(data.timeouts, dtype=bool))
        f.create_dataset("episode_index", data=np.asarray(data.episode_index, dtype=np.int64))
        f.create_dataset("episode_return", data=np.asarray(data.episode_return, dtype=np.float32))
        f.create_dataset("step_index", data=np.asarray(data.step_index, dtype=np.int64))
        for k, v in data.attrs.items():
            f.attrs[k] = v if isinstance(v, str | int | float) else json.dumps(v, default=str)
    return Path(path)


def _read(f: h5py.Group, key: str, path: Path) -> np.ndarray:
    node = f[key]
    if not isinstance(node, h5py.Dataset):
        raise MoodError(f"{path}: '{key}' is a group, not an array: the file is not a transition data set")
    arr = node[()]
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf":
        raise MoodError(f"{path}: '{key}' has dtype {getattr(arr, 'dtype', type(arr))}, "
                        "expected numbers: rewrite it as float32")
    return arr


def load_dataset(path: str | Path) -> TransitionData:
    """Read and validate a data set; every problem becomes one :class:`MoodError` line.

    ``path`` is an HDF5 file (mood's or D4RL's layout) or a Minari data set folder.
    """
    path = Path(path)
    file = _minari_file(path) if path.is_dir() else path
    if not file.is_file():
        raise MoodError(f"data set {path} does not exist: pass an HDF5 file written by `mood collect`, "
                        "a D4RL-style file or a Minari data set folder")
    try:
        f = h5py.File(file, "r")
    except OSError:
        raise MoodError(f"{file} is not a readable HDF5 file (corrupt or truncated): "
                        "re-create it with `mood collect` or `mood split`") from None
    try:
        with f:
            minari = "observations" not in f and any(k.startswith("episode_") for k in f)
            arrays, attrs = _read_minari(f, file) if minari else _read_flat(f, path)
    except MoodError:
        raise
    except Exception as exc:  # noqa: BLE001 - h5py raises many types on damaged files
        raise MoodError(f"{path} could not be read ({type(exc).__name__}): the file is damaged; "
                        "re-create it with `mood collect`") from None
    return _validate(arrays, attrs, path)


def _read_flat(f: h5py.File, path: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The step-aligned columns and attributes of a file in mood's or D4RL's flat layout."""
    missing = [k for k in ("observations", "actions", "rewards", "terminals") if k not in f]
    if missing:
        raise MoodError(f"{path} lacks the key(s) {', '.join(missing)}: a data set needs the D4RL "
                        f"keys {', '.join(KEYS)}")
    arrays = {k: _read(f, k, path) for k in COLUMNS if k in f}
    attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    return arrays, {k: (v.item() if isinstance(v, np.generic) else v) for k, v in attrs.items()}


def _minari_file(folder: Path) -> Path:
    """``main_data.hdf5`` of a Minari data set folder (given as the folder or its ``data/``)."""
    for d in (folder, folder / "data"):
        if (d / "main_data.hdf5").is_file():
            return d / "main_data.hdf5"
    raise MoodError(f"{folder} is a folder without main_data.hdf5 (in it or in data/): pass an HDF5 file "
                    "or a Minari data set folder")


def _read_minari(f: h5py.File, file: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Flatten a Minari file's ``episode_i`` groups into the step-aligned columns."""
    names = sorted((k for k in f if k.startswith("episode_")), key=lambda k: int(k.split("_")[1]))
    cols: dict[str, list[np.ndarray]] = {k: [] for k in (*KEYS, "episode_index")}
    for i, name in enumerate(names):
        g = f[name]
        for k in ("observations", "actions", "rewards", "terminations", "truncations"):
            if k not in g:
                raise MoodError(f"{file}: {name} lacks '{k}': the file is not a Minari data set")
            if not isinstance(g[k], h5py.Dataset):
                raise MoodError(f"{file}: {name}/{k} is a group (a Dict or Tuple space): mood needs flat Box "
                                "observations and actions; flatten them before loading")
        obs, act = _read(g, "observations", file), _read(g, "actions", file)
        rew = _read(g, "rewards", file).reshape(-1)
        if obs.ndim != 2 or act.ndim != 2:
            raise MoodError(f"{file}: {name} has observations of shape {obs.shape} and actions of shape "
                            f"{act.shape}: mood needs Box spaces (steps x features); a Discrete action space "
                            "is not supported")
        if obs.shape[0] != act.shape[0] + 1 or rew.shape[0] != act.shape[0]:
            raise MoodError(f"{file}: {name} has {obs.shape[0]} observations, {len(act)} actions and {len(rew)} "
                            "rewards: a Minari episode of T steps holds T + 1 observations")
        cols["observations"].append(obs[:-1])
        cols["next_observations"].append(obs[1:])
        cols["actions"].append(act)
        cols["rewards"].append(rew)
        cols["terminals"].append(_read(g, "terminations", file).reshape(-1).astype(bool))
        cols["timeouts"].append(_read(g, "truncations", file).reshape(-1).astype(bool))
        cols["episode_index"].append(np.full(len(act), i, dtype=np.int64))
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    attrs: dict[str, Any] = {"source": "minari"}
    meta_path = file.parent / "metadata.json"
    if meta_path.is_file():
        try:
            meta = json.loads(meta_path.read_text())
            spec = meta.get("env_spec")
            spec = json.loads(spec) if isinstance(spec, str) else spec
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise MoodError(f"{meta_path} is not valid JSON: restore it from the data set's source") from None
        if isinstance(spec, dict) and isinstance(spec.get("id"), str):
            attrs["env_id"] = spec["id"]
        if isinstance(meta.get("dataset_id"), str):
            attrs["dataset_id"] = meta["dataset_id"]
    return arrays, attrs


def _validate(a: dict[str, np.ndarray], attrs: dict[str, Any], path: Path) -> TransitionData:
    obs, act = a["observations"], a["actions"]
    if obs.ndim != 2 or act.ndim != 2:
        raise MoodError(f"{path}: observations and actions must be 2-D (rows x features), got shapes "
                        f"{obs.shape} and {act.shape}")
    n = obs.shape[0]
    if n == 0:
        raise MoodError(f"{path} holds no transitions: collect more episodes or widen the split range")
    rew = a["rewards"].reshape(-1) if a["rewards"].ndim == 2 and a["rewards"].shape[1] == 1 else a["rewards"]
    if "timeouts" not in a:
        a["timeouts"] = np.zeros(n, dtype=bool)
    if "next_observations" not in a:
        raise MoodError(f"{path} lacks 'next_observations': mood needs them to form (s, a, s', r) tuples; "
                        "export them from your logger (D4RL 'next_observations')")
    cols = {"actions": act, "rewards": rew, "next_observations": a["next_observations"],
            "terminals": a["terminals"], "timeouts": a["timeouts"]}
    for k, v in cols.items():
        if v.shape[0] != n:
            raise MoodError(f"{path}: '{k}' has {v.shape[0]} rows but observations has {n}: "
                            "every key must have one row per transition")
    if a["next_observations"].shape != obs.shape:
        raise MoodError(f"{path}: next_observations has shape {a['next_observations'].shape} but "
                        f"observations has {obs.shape}")
    if rew.ndim != 1:
        raise MoodError(f"{path}: rewards must be one number per row, got shape {rew.shape}")
    for k in ("observations", "actions", "next_observations"):
        arr = obs if k == "observations" else cols[k]
        bad = ~np.isfinite(arr).all(axis=1)
        if bad.any():
            raise MoodError(f"{path}: '{k}' has NaN or inf in {int(bad.sum())} row(s), first at row "
                            f"{int(np.argmax(bad))}: drop those transitions before fitting")
    if not np.isfinite(rew).all():
        raise MoodError(f"{path}: 'rewards' has NaN or inf at row {int(np.argmax(~np.isfinite(rew)))}: "
                        "drop those transitions before fitting")
    terminals, timeouts = a["terminals"].astype(bool).reshape(n), a["timeouts"].astype(bool).reshape(n)
    ep, ret, step = _episode_columns(a, terminals | timeouts, rew, path)
    return TransitionData(
        observations=obs.astype(np.float32),
        actions=act.astype(np.float32),
        rewards=rew.astype(np.float32),
        next_observations=a["next_observations"].astype(np.float32),
        terminals=terminals,
        timeouts=timeouts,
        episode_index=ep,
        episode_return=ret,
        step_index=step,
        attrs=attrs,
    )


def _episode_columns(a: dict[str, np.ndarray], ends: np.ndarray, rew: np.ndarray,
                     path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``episode_index``, ``episode_return`` and ``step_index``: read where the file has them, else derived
    from the episode ends (``terminals | timeouts``) and the rewards."""
    n = len(ends)
    if "episode_index" in a:
        ep = a["episode_index"].astype(np.int64).reshape(-1)
        if ep.shape[0] != n:
            raise MoodError(f"{path}: 'episode_index' has {ep.shape[0]} rows, expected {n}")
    else:
        ep = np.concatenate([[0], np.cumsum(ends[:-1])]).astype(np.int64)
    if "episode_return" in a:
        ret = a["episode_return"].astype(np.float32).reshape(-1)
        if ret.shape[0] != n or not np.isfinite(ret).all():
            raise MoodError(f"{path}: 'episode_return' must be finite with {n} rows")
    else:
        sums = np.zeros(ep.max() + 1, dtype=np.float64)
        np.add.at(sums, ep, rew)
        ret = sums[ep].astype(np.float32)
    if "step_index" in a:
        step = a["step_index"].astype(np.int64).reshape(-1)
        if step.shape[0] != n:
            raise MoodError(f"{path}: 'step_index' has {step.shape[0]} rows, expected {n}")
    else:
        new_ep = np.concatenate([[True], ep[1:] != ep[:-1]])
        starts = np.flatnonzero(new_ep)
        step = np.arange(n) - np.repeat(starts, np.diff(np.append(starts, n)))
    return ep, ret, step
