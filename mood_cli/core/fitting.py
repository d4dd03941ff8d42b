"""The supervised fitting loop shared by the flow, the mapper and the baseline models.

One epoch is one pass over the training rows in a seeded random order, in minibatches.
After every epoch ``on_epoch(epoch, train_loss)`` runs (evaluation, metrics, progress);
a non-finite loss stops the fit with a clear error before anything is written.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable

import torch
from torch import Tensor

from mood_cli.core.errors import MoodError

__all__ = ["fit", "resolve_device", "batched", "loop_state", "restore_loop"]


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present; ``cuda`` without a GPU is a clear error."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise MoodError("--device cuda was asked for but no CUDA GPU is visible: use --device cpu or auto")
    if name != "cpu" and not name.startswith("cuda"):
        raise MoodError(f"unknown device '{name}': use cpu, cuda or auto")
    return torch.device(name)


def loop_state(epoch: int, opt: torch.optim.Optimizer, gen: torch.Generator) -> dict:
    """What a training loop needs to continue bit-identically: the epoch, optimiser, shuffling generator, torch RNG."""
    return {"epoch": epoch, "opt": opt.state_dict(), "gen": gen.get_state(), "rng": torch.get_rng_state()}


def restore_loop(state: dict, opt: torch.optim.Optimizer, gen: torch.Generator) -> int:
    """Put :func:`loop_state`'s state back; returns the epoch it was taken after."""
    opt.load_state_dict(state["opt"])
    gen.set_state(state["gen"])
    torch.set_rng_state(state["rng"])
    return int(state["epoch"])


def fit(loss_fn: Callable[[Tensor], Tensor], params: Iterable[torch.nn.Parameter], n_rows: int,
        epochs: int, batch_size: int, lr: float, weight_decay: float, seed: int,
        on_epoch: Callable[[int, float], None], device: torch.device | str = "cpu",
        checkpoint: Callable[[int, dict], None] | None = None, every: int = 0,
        restore: dict | None = None) -> None:
    """Minimise ``loss_fn(rows)`` (mean over a minibatch of row indices) with Adam.

    Every ``every`` epochs ``checkpoint(epoch, state)`` receives the loop's own state (the
    optimiser, the shuffling generator and torch's RNG); passing that state back as
    ``restore`` continues exactly where it stopped, so a resumed fit ends bit-identical
    to an uninterrupted one on the CPU.
    """
    params = list(params)
    opt = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
    gen = torch.Generator().manual_seed(seed)
    first = 1 if restore is None else restore_loop(restore, opt, gen) + 1
    for epoch in range(first, epochs + 1):
        perm = torch.randperm(n_rows, generator=gen).to(device)
        total, count = 0.0, 0
        for start in range(0, n_rows, batch_size):
            rows = perm[start:start + batch_size]
            loss = loss_fn(rows)
            if not torch.isfinite(loss):
                raise MoodError(f"training diverged at epoch {epoch} (loss = {loss.item()}): lower --lr, "
                                "raise the regularisation, or check the data for outliers")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            total += loss.item() * rows.numel()
            count += rows.numel()
        on_epoch(epoch, total / max(count, 1))
        if checkpoint is not None and every > 0 and epoch % every == 0 and epoch < epochs:
            checkpoint(epoch, loop_state(epoch, opt, gen))


@torch.no_grad()
def batched(fn: Callable[[Tensor], Tensor], x: Tensor, size: int = 65536) -> Tensor:
    """Apply ``fn`` to ``x`` in chunks (bounded memory for whole-data-set passes)."""
    return torch.cat([fn(x[i:i + size]) for i in range(0, x.shape[0], size)])
