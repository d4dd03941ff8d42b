r"""The flow world of MOOD-CRL (causal graph) and MOOD-RL (no graph).

MOOD-CRL's prediction (the paper's Sec. III-A, eq. (2)), with ``F`` the flow and ``G`` the base-space mapper:

.. math:: \hat x = F^{-1}\big(G(F(s, a, s, 0))\big), \qquad \log p = \log p_F(\hat x)

Because ``s`` and ``a`` have no parents among ``s'`` and ``r``, their base coordinates
are equal in ``F(s, a, s', r)`` and ``F(s, a, s, 0)``; ``G`` predicts only the ``s'`` and
``r`` coordinates and passes ``u_s, u_a`` through, so the inverse conditions on the true
``s, a``. MOOD-RL's flow, masked by the complete time-ordered DAG, has the same structure; only
the unmasked ablation (alternating orders) needs ``G`` to map all coordinates.

With that structure the log density separates into the factors of the time order (Sec. III-C's
OOD score, split), each a sum of per-coordinate terms of the same inverse pass
(:meth:`~mood_cli.models.flows.TupleFlow.decode_near_parts`):

.. math:: \log p(x) = \underbrace{\log p(s)}_{\text{state}} + \underbrace{\log p(a \mid s)}_{\text{action}}
          + \underbrace{\log p(s', r \mid s, a)}_{\text{transition}}
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import Tensor, nn

from mood_cli.models.counterfactual import counterfactual_tuple, generations
from mood_cli.models.flows import TupleFlow
from mood_cli.models.layers import mlp
from mood_cli.models.worlds.base import WorldModel

__all__ = ["Mapper", "perturbed", "output_generations", "FlowWorld", "FACTORS", "factor_sums"]

FACTORS = ("state", "action", "transition")  # log p(s), log p(a | s), log p(s', r | s, a)


def factor_sums(parts: Tensor, obs_dim: int, act_dim: int) -> Tensor:
    """Per-coordinate log densities (B, D) -> the three factors (B, 3) in the order of ``FACTORS``."""
    n, m = obs_dim, act_dim
    return torch.stack([parts[:, :n].sum(1), parts[:, n:n + m].sum(1), parts[:, n + m:].sum(1)], dim=1)


class Mapper(nn.Module):
    """``G``: an MLP in base space from ``u~`` (all D coordinates) to the predicted coordinates."""

    def __init__(self, features: int, outputs: Sequence[int], hidden: Sequence[int] = (512, 512, 512, 512),
                 activation: str = "leaky_relu") -> None:
        super().__init__()
        self.config = {"features": features, "outputs": list(outputs), "hidden": list(hidden),
                       "activation": activation}
        self.register_buffer("outputs", torch.as_tensor(list(outputs), dtype=torch.long))
        self.net = mlp(features, len(outputs), hidden, activation)
        # The usual case, pass-through of (u_s, u_a): the outputs are the trailing coordinates.
        first = features - len(outputs)
        self.tail = first if list(outputs) == list(range(first, features)) else None

    def forward(self, u_tilde: Tensor) -> Tensor:
        """The full predicted base vector: ``u~`` with the output coordinates replaced by G's."""
        if self.tail is not None:
            return torch.cat([u_tilde[:, :self.tail], self.net(u_tilde)], dim=1)
        u = u_tilde.clone()
        u[:, self.outputs] = self.net(u_tilde)
        return u


def perturbed(s: Tensor, a: Tensor) -> Tensor:
    """The perturbed tuple ``x~ = (s, a, s, 0)``."""
    return torch.cat([s, a, s, torch.zeros_like(s[:, :1])], dim=1)


def output_generations(adjacency: Tensor, first: int) -> int:
    """Topological generations of the sub-DAG on variables ``first..D-1`` (the s' and r block)."""
    return len(generations(adjacency[first:, first:]))


class FlowWorld(WorldModel):
    """MOOD-CRL (causal flow) and MOOD-RL (flow without graph): ``F^{-1}(G(F(s, a, s, 0)))``."""

    kind = "flow"

    def __init__(self, facts: dict[str, Any], flow: TupleFlow, mapper: Mapper) -> None:
        super().__init__(facts)
        self.flow, self.mapper = flow, mapper
        n, m = self.obs_dim, self.act_dim
        # With pass-through of u_s, u_a, the inverse only solves the generations of the (s', r) block.
        self.passes = output_generations(flow.adjacency, n + m) if flow.adjacency is not None else None
        #: ``G`` passes ``u_s, u_a`` through a masked flow: the log density's factors exist
        self.separable = self.passes is not None and len(mapper.config["outputs"]) == flow.config["features"] - n - m

    def predict(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.predict_factors(s, a)[:3]

    def predict_factors(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
        n, m = self.obs_dim, self.act_dim
        factors = None
        if self.separable:
            u_tilde, trace = self.flow.encode_trace(perturbed(s, a))
            x_hat, parts = self.flow.decode_near_parts(self.mapper(u_tilde), trace, self.passes)
            factors = factor_sums(parts, n, m)
            log_p = parts.sum(-1)
        else:
            x_hat = self.flow.decode(self.mapper(self.flow.encode(perturbed(s, a))))
            log_p = self.flow.log_prob(x_hat)
        return x_hat[:, n + m:2 * n + m], x_hat[:, -1], log_p, factors

    def counterfactual(self, s: Tensor, a: Tensor, s_next: Tensor, r: Tensor,
                       do: dict[int, Tensor | float]) -> tuple[Tensor, Tensor, Tensor]:
        """Abduct ``u = F(s, a, s', r)``, set ``do``, decode the descendants (:mod:`mood_cli.models.counterfactual`)."""
        n, m = self.obs_dim, self.act_dim
        x_cf, log_p = self.counterfactual_tuple(torch.cat([s, a, s_next, r[:, None]], dim=1), do)
        return x_cf[:, n + m:2 * n + m], x_cf[:, -1], log_p

    def counterfactual_tuple(self, x: Tensor, do: dict[int, Tensor | float]) -> tuple[Tensor, Tensor]:
        """The whole counterfactual tuple ``(s*, a*, s'*, r*)`` of factual tuples ``x`` and its ``log p``."""
        return counterfactual_tuple(self.flow, x, do)

    def to_checkpoint(self) -> dict[str, Any]:
        return {"world_kind": self.kind, "facts": self.facts, **self.flow.to_checkpoint(),
                "mapper_config": dict(self.mapper.config),
                "mapper_state": {k: v.detach().cpu() for k, v in self.mapper.state_dict().items()}}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> FlowWorld:
        mapper = Mapper(**blob["mapper_config"])
        mapper.load_state_dict(blob["mapper_state"])
        return cls(blob["facts"], TupleFlow.from_checkpoint(blob), mapper)
