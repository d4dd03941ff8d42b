"""``mood split``: select episodes (or states) of a data set, deterministically from the seed.

``--quality low`` keeps episodes [0, 2000); ``--quality medium`` keeps [2000, 3000) and
subsamples its transitions (without replacement, seeded) to the size of the low set,
as in the paper. ``--episodes START:STOP`` keeps any range; ``--max-rows N`` subsamples.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from ..artifacts import check_output_path, provenance
from ..datasets import load_dataset, save_dataset
from ..errors import MoodError

__all__ = ["SplitConfig", "SplitResult", "run_split", "parse_range", "QUALITIES"]

QUALITIES = {"low": (0, 2000), "medium": (2000, 3000)}


def parse_range(text: str) -> tuple[int, int]:
    """``"START:STOP"`` -> (start, stop), a half-open range of episode indices."""
    try:
        a, b = text.split(":")
        start, stop = int(a), int(b)
    except ValueError:
        raise MoodError(f"range '{text}' is not START:STOP with two integers, e.g. 0:2000") from None
    if start < 0 or stop <= start:
        raise MoodError(f"range '{text}' is empty or negative: need 0 <= START < STOP")
    return start, stop


@dataclass
class SplitConfig:
    data: str
    output: str
    quality: str | None = None
    episodes: str | None = None
    max_rows: int | None = None
    seed: int = 0


@dataclass
class SplitResult:
    output: Path
    transitions: int
    episodes: int
    top10_return: float


def run_split(cfg: SplitConfig) -> SplitResult:
    if (cfg.quality is None) == (cfg.episodes is None):
        raise MoodError("give exactly one of --quality (low, medium) or --episodes START:STOP")
    if cfg.quality is not None and cfg.quality not in QUALITIES:
        raise MoodError(f"unknown --quality '{cfg.quality}': choose low or medium")
    out = check_output_path(cfg.output, [cfg.data])
    data = load_dataset(cfg.data)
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
    if cfg.quality == "medium" and target is None:
        lo, hi = QUALITIES["low"]
        target = int(((data.episode_index >= lo) & (data.episode_index < hi)).sum())
    if target is not None and target < len(rows):
        rng = np.random.default_rng(cfg.seed)
        rows = np.sort(rng.choice(rows, size=target, replace=False))
    sub = data.select(rows)
    sub.attrs["provenance"] = json.dumps(provenance("split", {**asdict(cfg), "range": [start, stop]},
                                                    {"data": cfg.data}))
    save_dataset(sub, out)
    return SplitResult(out, len(sub), len(np.unique(sub.episode_index)), sub.top_return(0.1))
