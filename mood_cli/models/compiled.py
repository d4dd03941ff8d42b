r"""A batched tensor function compiled with ``torch.compile`` (inductor) at a few fixed batch sizes.

A world model's step is a fixed graph of small matrix products and element-wise operations; at the
batch sizes policy learners use (1 to 64 episodes) its cost is per-operation overhead, not
arithmetic. Inductor fuses the element-wise operations into a few C++ kernels and, with
``cpp_wrapper``, calls them and the matrix products without re-entering Python, while ``freezing``
folds the weights (a masked MADE's ``W * mask``) into constants. A static graph per batch size
compiles fastest and runs fastest, so rows are padded up to the next power of two (copies of the
first row, dropped from the outputs): a rollout whose alive episodes shrink from 10 to 1 compiles
five graphs, not ten.

The compiled arithmetic is the same as eager's up to the order of floating-point operations inside
fused kernels: results agree to about 1e-6 (tested), not bit for bit. Compiling needs a C++ compiler;
where it fails, the function runs eagerly and the failure is reported once as a warning.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import torch
from torch import Tensor

__all__ = ["RowCompiled", "bucket", "INDUCTOR_OPTIONS"]

INDUCTOR_OPTIONS: dict[str, Any] = {"cpp_wrapper": True, "freezing": True}
_MAX_GRAPHS = 64  # dynamo's recompile limit, raised so that every batch-size bucket keeps its graph


def bucket(rows: int) -> int:
    """The padded batch size: the smallest power of two >= ``rows``.

    >>> [bucket(n) for n in (1, 2, 3, 10, 64, 65)]
    [1, 2, 4, 16, 64, 128]
    """
    return 1 << max(rows - 1, 0).bit_length()


class RowCompiled:
    """``fn(*tensors)`` compiled per padded batch size; the outputs (tensors or None) are cut back to the rows."""

    def __init__(self, fn: Callable[..., tuple[Tensor | None, ...]]) -> None:
        self.eager = fn
        limit = torch._dynamo.config.recompile_limit
        torch._dynamo.config.recompile_limit = max(limit, _MAX_GRAPHS)
        self.compiled = torch.compile(fn, fullgraph=True, dynamic=False, options=INDUCTOR_OPTIONS)
        self.failed: str | None = None

    def __call__(self, *args: Tensor) -> tuple[Tensor | None, ...]:
        if self.failed is not None:
            return self.eager(*args)
        rows = args[0].shape[0]
        pad = bucket(rows) - rows
        if pad:
            args = tuple(torch.cat([x, x[:1].expand(pad, *x.shape[1:])]) for x in args)
        try:
            out = self.compiled(*args)
        except Exception as exc:  # no C++ compiler, an unsupported op: run eagerly from now on
            self.failed = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
            warnings.warn(f"torch.compile failed, the world steps eagerly instead ({self.failed})", stacklevel=2)
            return self.eager(*(x[:rows] for x in args))
        return tuple(None if o is None else o[:rows] for o in out)
