"""Summary statistics used wherever runs are aggregated.
"""

from __future__ import annotations

import math

__all__ = ["mean_se"]


def mean_se(xs: list[float]) -> tuple[float, float]:
    m = sum(xs) / len(xs)
    if len(xs) < 2:
        return m, 0.0
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1) / len(xs))
