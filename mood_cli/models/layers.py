"""Building blocks shared by flows, world models, critics and policies: activations, MLPs, standardisation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

__all__ = ["ACTIVATIONS", "mlp", "standardization"]


ACTIVATIONS: dict[str, type[nn.Module]] = {
    "tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU, "silu": nn.SiLU,
}


def mlp(inp: int, out: int, hidden: Sequence[int], activation: str = "tanh",
        out_gain: float | None = None) -> nn.Sequential:
    """A plain MLP; with ``out_gain`` the layers get orthogonal init (CleanRL style)."""
    act = ACTIVATIONS[activation]
    layers: list[nn.Module] = []
    sizes = [inp, *hidden]
    for a, b in zip(sizes[:-1], sizes[1:], strict=True):
        layers += [nn.Linear(a, b), act()]
    layers.append(nn.Linear(sizes[-1], out))
    if out_gain is not None:
        linears = [m for m in layers if isinstance(m, nn.Linear)]
        for lin in linears:
            nn.init.orthogonal_(lin.weight, gain=math.sqrt(2) if lin is not linears[-1] else out_gain)
            nn.init.zeros_(lin.bias)
    return nn.Sequential(*layers)


def standardization(x: Tensor) -> tuple[Tensor, Tensor]:
    """Per-feature mean and std; a constant feature gets std 1 (it stays constant, not inf)."""
    mean, std = x.mean(0), x.std(0)
    std = torch.where(std > 1e-6 * (1 + mean.abs()), std, torch.ones_like(std))
    return mean, std

