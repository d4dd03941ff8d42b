"""Summary statistics used wherever runs and episodes are aggregated.

>>> mean_se([1.0, 2.0, 3.0])
(2.0, 0.5773502691896257)
>>> means = WindowMeans(("loss",))
>>> means.add({"loss": 1.0}); means.add({"loss": 3.0})
>>> means.pop(), means.pop()
({'loss': 2.0}, {'loss': nan})
>>> final_score([(0, 5.0), (100, 10.0), (200, 20.0), (300, 30.0), (400, 70.0)])
40.0
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

__all__ = ["mean_se", "WindowMeans", "final_score", "FINAL_EVALS"]

FINAL_EVALS = 3  # a policy run's final score: the mean return of its last this many evaluations


def mean_se(xs: Sequence[float]) -> tuple[float, float]:
    """Mean and standard error ``sqrt(sum (x - m)^2 / (n - 1) / n)`` (0 for a single value)."""
    m = sum(xs) / len(xs)
    if len(xs) < 2:
        return m, 0.0
    return m, math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1) / len(xs))


def final_score(curve: Sequence[tuple[int, float]], last: int = FINAL_EVALS) -> float:
    """A policy run's final score: the mean return of the last ``last`` evaluations of its curve
    [(training episodes, real return)], or of all of them where it has fewer. The evaluation at episode 0
    (the untrained policy) counts only where it is the only one.

    >>> final_score([(0, 5.0), (20, 9.0)]), final_score([(0, 5.0)])
    (9.0, 5.0)
    """
    if not curve:
        raise ValueError("a training curve without evaluations has no final score")
    trained = [r for episodes, r in curve if episodes > 0] or [curve[-1][1]]
    tail = trained[-last:]
    return sum(tail) / len(tail)


class WindowMeans:
    """Means of named statistics over the updates since the last :meth:`pop` (NaN where there were none)."""

    def __init__(self, keys: Iterable[str]) -> None:
        self.keys = tuple(keys)
        self._sums = dict.fromkeys(self.keys, 0.0)
        self._count = 0

    def add(self, stats: Mapping[str, float]) -> None:
        for k in self.keys:
            self._sums[k] += float(stats[k])
        self._count += 1

    def pop(self) -> dict[str, float]:
        out = {k: (s / self._count if self._count else math.nan) for k, s in self._sums.items()}
        self._sums = dict.fromkeys(self.keys, 0.0)
        self._count = 0
        return out
