r"""The MLP baseline world: a network that maps (s, a) straight to (s' - s, r) or to (s', r).

``target="delta"`` regresses the change ``s' - s`` (the usual dynamics-model parameterisation);
``target="next"`` regresses ``s'`` itself, the paper's MLP baseline.

Inputs and targets are standardised with the training data's statistics; the loss is
L1 on the standardised targets (as the mapper G of MOOD-CRL), and the network is the
paper's (512, 512, 512, 512) with LeakyReLU. It has no density, so ``log_p = +inf``:
an MLP world never truncates an episode as out of distribution.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor

from mood_cli.models.layers import mlp
from mood_cli.models.worlds.base import WorldModel

__all__ = ["MLPWorld", "mlp_targets", "MLP_TARGETS"]

MLP_TARGETS = ("delta", "next")


def mlp_targets(s: Tensor, s_next: Tensor, r: Tensor, target: str = "delta") -> Tensor:
    """The regression target ``(s' - s, r)`` (``delta``) or ``(s', r)`` (``next``)."""
    return torch.cat([s_next - s if target == "delta" else s_next, r[:, None]], dim=1)


class MLPWorld(WorldModel):
    """``(s', r) = (s, 0) + unstandardise(net(standardise(s, a)))`` (delta), or without the ``(s, 0)`` (next)."""

    kind = "mlp"

    def __init__(self, facts: dict[str, Any], hidden: Sequence[int] = (512, 512, 512, 512),
                 activation: str = "leaky_relu", stats: dict[str, Tensor] | None = None,
                 target: str = "delta") -> None:
        super().__init__(facts)
        if target not in MLP_TARGETS:
            raise ValueError(f"target must be one of {MLP_TARGETS}, got {target!r}")
        n, m = self.obs_dim, self.act_dim
        self.target = target
        self.config = {"hidden": list(hidden), "activation": activation, "target": target}
        self.net = mlp(n + m, n + 1, hidden, activation)
        self.register_io_stats(stats)

    def standardized_output(self, s: Tensor, a: Tensor) -> Tensor:
        return self.net((torch.cat([s, a], dim=1) - self.in_mean) / self.in_std)

    def predict(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        out = self.standardized_output(s, a) * self.out_std + self.out_mean
        logp = torch.full((s.shape[0],), float("inf"), device=s.device)
        return (s + out[:, :-1] if self.target == "delta" else out[:, :-1]), out[:, -1], logp

    def to_checkpoint(self) -> dict[str, Any]:
        return {"world_kind": self.kind, "facts": self.facts, "mlp_config": dict(self.config),
                "mlp_state": {k: v.detach().cpu() for k, v in self.state_dict().items()}}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> MLPWorld:
        world = cls(blob["facts"], **blob["mlp_config"])  # no "target": written when the MLP was delta only
        world.load_state_dict(blob["mlp_state"])
        return world

