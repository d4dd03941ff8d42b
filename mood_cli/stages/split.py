"""``mood split``: select episodes (or states) of a data set, deterministically from the seed.

``--quality low`` keeps episodes [0, 2000); ``--quality medium`` keeps [2000, 3000) and
subsamples its transitions (without replacement, seeded) to the size of the low set,
as in the paper. ``--episodes START:STOP`` keeps any range; ``--max-rows N`` subsamples.
``states="START:STOP"`` keeps the transitions whose state s_t has a state index in the
range: on ``mood/Grid15x15-v0`` that is the cell number, so ``45:225`` is the paper's
training set (every row but the top three) and ``0:45`` its test set.

``env="ENV"`` stamps the env id into a data set that names none (a D4RL file, a third-party
log), after checking its dimensions against the env, so every later stage finds the env
with no flags; on a data set that names an env it must agree.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mood_cli.core.artifacts import check_output_path, provenance
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import TransitionData, load_dataset, save_dataset
from mood_cli.envs.grid import GRID_ID, state_index
from mood_cli.envs.real import env_facts, resolve_env
from mood_cli.stages.configs import SplitConfig

__all__ = ["SplitConfig", "SplitResult", "run_split", "parse_range", "state_rows", "stamp_env", "QUALITIES"]

QUALITIES = {"low": (0, 2000), "medium": (2000, 3000)}


def parse_range(text: str) -> tuple[int, int]:
    """``"START:STOP"`` -> (start, stop), a half-open range of episode (or state) indices."""
    try:
        a, b = text.split(":")
        start, stop = int(a), int(b)
    except ValueError:
        raise MoodError(f"range '{text}' is not START:STOP with two integers, e.g. 0:2000") from None
    if start < 0 or stop <= start:
        raise MoodError(f"range '{text}' is empty or negative: need 0 <= START < STOP")
    return start, stop


@dataclass
class SplitResult:
    output: Path
    transitions: int
    episodes: int
    top10_return: float


def state_rows(data: TransitionData, text: str, source: str) -> np.ndarray:
    """Rows whose state s_t has a state index in the half-open range ``text`` (grid data only)."""
    start, stop = parse_range(text)
    if data.env_id != GRID_ID:
        raise MoodError(f"--states selects by the grid's state index but {source} was collected on "
                        f"{data.env_id or 'an unnamed env'}, which has no discrete states: use --episodes")
    s = state_index(data.observations)
    rows = np.flatnonzero((s >= start) & (s < stop))
    if len(rows) == 0:
        raise MoodError(f"{source} has no transitions from states [{start}, {stop}) (it has states "
                        f"{int(s.min())}..{int(s.max())}): choose another --states range")
    return rows


def stamp_env(data: TransitionData, source: str, env: str | None, env_module: str | None) -> None:
    """Set ``data``'s env id from ``--env`` after checking the dimensions (an env it names must agree)."""
    env_id = resolve_env(data.env_id, env, env_module, source)
    facts = env_facts(env_id)
    if (facts["obs_dim"], facts["act_dim"]) != (data.obs_dim, data.act_dim):
        raise MoodError(f"{env_id} has {facts['obs_dim']} observation and {facts['act_dim']} action dimensions "
                        f"but {source} has {data.obs_dim} and {data.act_dim}: pass the env it was collected on")
    data.attrs["env_id"] = env_id


def run_split(cfg: SplitConfig) -> SplitResult:
    if sum(x is not None for x in (cfg.quality, cfg.episodes, cfg.states)) != 1:
        raise MoodError("give exactly one of --quality (low, medium), --episodes START:STOP or --states START:STOP")
    if cfg.quality is not None and cfg.quality not in QUALITIES:
        raise MoodError(f"unknown --quality '{cfg.quality}': choose low or medium")
    if cfg.max_rows is not None and cfg.max_rows < 1:
        raise MoodError(f"--max-rows must be at least 1, got {cfg.max_rows}: leave it out to keep every row")
    out = check_output_path(cfg.output, [cfg.data])
    data = load_dataset(cfg.data)
    if cfg.env is not None or cfg.env_module is not None:
        stamp_env(data, cfg.data, cfg.env, cfg.env_module)
    if cfg.states is not None:
        rows = state_rows(data, cfg.states, cfg.data)
        return _write(cfg, data, rows, out, {"states": list(parse_range(cfg.states))}, cfg.max_rows)
    start, stop = QUALITIES[cfg.quality] if cfg.quality else parse_range(cfg.episodes or "")
    have = int(data.episode_index.max()) + 1
    if start >= have:
        raise MoodError(f"{cfg.data} has episodes [0, {have}) so the range [{start}, {stop}) selects "
                        f"nothing: collect more episodes or choose a range below {have}")
    if stop > have:
        raise MoodError(f"{cfg.data} has only {have} episodes but the range ends at {stop}: "
                        f"collect at least {stop} episodes or use --episodes {start}:{have}")
    rows = np.flatnonzero((data.episode_index >= start) & (data.episode_index < stop))
    target = cfg.max_rows
    if cfg.quality == "medium":  # as many transitions as the low set, and no more than --max-rows
        lo, hi = QUALITIES["low"]
        low_rows = int(((data.episode_index >= lo) & (data.episode_index < hi)).sum())
        target = low_rows if target is None else min(target, low_rows)
    return _write(cfg, data, rows, out, {"range": [start, stop]}, target)


def _write(cfg: SplitConfig, data: TransitionData, rows: np.ndarray, out: Path, selected: dict,
           target: int | None) -> SplitResult:
    """Subsample ``rows`` to at most ``target`` (seeded), record the provenance, write atomically."""
    if target is not None and target < len(rows):
        rng = np.random.default_rng(cfg.seed)
        rows = np.sort(rng.choice(rows, size=target, replace=False))
    sub = data.select(rows)
    sub.attrs["provenance"] = json.dumps(provenance("split", {**asdict(cfg), **selected}, {"data": cfg.data}))
    save_dataset(sub, out)
    return SplitResult(out, len(sub), len(np.unique(sub.episode_index)), sub.top_return(0.1))
