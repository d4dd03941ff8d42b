r"""Causal normalizing flows over transition tuples ``x = (s, a, s', r)``.

:class:`TupleFlow` is a masked autoregressive flow (zuko's MAF, affine transforms) on
standardised tuples ``z = (x - mu) / sigma``. With a causal graph, every layer uses the
graph's adjacency ``A`` (``A[i, j]``: ``x_j`` is a parent of ``x_i``), so the whole flow's
Jacobian :math:`\partial u_i / \partial x_j` is zero unless there is a directed path
``j -> i`` in the DAG, and the inverse needs one pass per topological generation. Without
a graph (MOOD-RL) the layers alternate the natural and the reversed variable order.

The density is reported in data space,
:math:`\log p_x(x) = \log p_z(z) - \sum_i \log \sigma_i`.

Example:
    >>> A = torch.eye(3, dtype=torch.bool); A[2, 0] = True
    >>> flow = TupleFlow(3, adjacency=A, transforms=2, hidden=(16,))
    >>> x = torch.randn(8, 3)
    >>> torch.allclose(flow.decode(flow.encode(x)), x, atol=1e-4)
    True
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
import zuko
from torch import Tensor, nn
from zuko.flows.autoregressive import MaskedAutoregressiveTransform

from mood_cli.models.layers import ACTIVATIONS

__all__ = ["TupleFlow"]

_LOG_SLOPE = abs(math.log(1e-3))  # zuko MonotonicAffineTransform's default minimum slope
Made = list[tuple[Tensor, Tensor, nn.Module | None]]  # one layer's MADE: (W * mask, b, activation) per linear


class TupleFlow(nn.Module):
    """A MAF over standardised tuples, optionally masked by a causal adjacency matrix."""

    def __init__(self, features: int, adjacency: Tensor | None = None, transforms: int = 5,
                 hidden: Sequence[int] = (64, 64, 64), activation: str = "elu",
                 mean: Tensor | None = None, std: Tensor | None = None) -> None:
        super().__init__()
        self.config = {"features": features, "transforms": transforms, "hidden": list(hidden),
                       "activation": activation, "causal": adjacency is not None}
        self.register_buffer("mean", torch.zeros(features) if mean is None else mean.float())
        self.register_buffer("std", torch.ones(features) if std is None else std.float())
        if adjacency is not None:
            adjacency = torch.as_tensor(adjacency, dtype=torch.bool)
            self.register_buffer("adjacency", adjacency.clone())
        else:
            self.adjacency = None
        act = ACTIVATIONS[activation]
        layers = []
        for i in range(transforms):
            if adjacency is not None:
                kw: dict[str, Any] = {"adjacency": adjacency}
            else:
                order = torch.arange(features)
                kw = {"order": order if i % 2 == 0 else order.flip(0)}
            layers.append(MaskedAutoregressiveTransform(features, hidden_features=tuple(hidden),
                                                        activation=act, **kw))
        base = zuko.lazy.UnconditionalDistribution(
            zuko.distributions.DiagNormal, torch.zeros(features), torch.ones(features), buffer=True)
        self.flow = zuko.lazy.Flow(layers, base)
        self._weights_cache: tuple[tuple, list] | None = None

    @property
    def passes(self) -> int:
        """Sequential passes one layer's inverse costs (generations of the DAG, or D)."""
        return int(self.flow.transform.transforms[0].passes)

    def standardize(self, x: Tensor) -> Tensor:
        return (x - self.mean) / self.std

    def encode(self, x: Tensor) -> Tensor:
        """``u = F(x)``: data to base space (one pass)."""
        return self.encode_trace(x)[0]

    def layer_weights(self) -> list[Made]:
        """Every layer's MADE as ``(W * mask, b, activation)`` triples, for the fused passes below.

        The last linear's rows are reordered from zuko's interleaved ``(shift_i, scale_i)`` to
        ``[shift | scale]``, so one matrix product gives both halves as contiguous blocks. Without
        autograd the triples are cached until a parameter changes (an optimiser step, a load or a
        device move changes its version or storage), which saves a third of a small-batch step.
        """
        if torch.is_grad_enabled():
            return self._masked_layers()
        key = tuple((p.data_ptr(), p._version) for p in self.parameters())
        if self._weights_cache is None or self._weights_cache[0] != key:
            self._weights_cache = (key, self._masked_layers())
        return self._weights_cache[1]

    def _masked_layers(self) -> list[Made]:
        layers = []
        for t in self.flow.transform.transforms:
            mods = list(t.hyper)
            triples = []
            for k, lin in enumerate(mods):
                if not isinstance(lin, nn.Linear):
                    continue
                w, b = lin.mask * lin.weight, lin.bias
                act = mods[k + 1] if k + 1 < len(mods) else None
                if act is None:
                    w, b = torch.cat([w[0::2], w[1::2]]), torch.cat([b[0::2], b[1::2]])
                triples.append((w, b, act))
            layers.append(triples)
        return layers

    @staticmethod
    def affine(made: Made, z: Tensor) -> tuple[Tensor, Tensor]:
        r"""One layer's affine parameters at ``z``: shift ``b`` and log-scale ``l``.

        zuko's :class:`MonotonicAffineTransform` bounds the raw scale ``a`` as
        :math:`l = a / (1 + |a| / |\log \text{slope}|)` (slope ``1e-3``), so the forward is
        ``y = z e^l + b`` and the inverse ``z = (y - b) / e^l``.
        """
        h = z
        for w, b, act in made:
            h = torch.addmm(b, h, w.t())
            if act is not None:
                h = act(h)
        shift, a = h.chunk(2, dim=-1)
        return shift, a / (1 + a.abs() / _LOG_SLOPE)

    def encode_trace(self, x: Tensor) -> tuple[Tensor, list[tuple[Tensor, Tensor]]]:
        """``u = F(x)`` and, for every layer, its affine parameters (shift, log-scale) at its input."""
        z = self.standardize(x)
        trace = []
        for made in self.layer_weights():
            shift, log_scale = self.affine(made, z)
            trace.append((shift, log_scale))
            z = z * log_scale.exp() + shift
        return z, trace

    def decode(self, u: Tensor) -> Tensor:
        """``x = F^{-1}(u)``: base to data space, each layer solved in its ``passes`` sweeps."""
        y = u
        for made, t in zip(reversed(self.layer_weights()), reversed(self.flow.transform.transforms), strict=True):
            y, _ = self._solve(made, y, self.affine(made, torch.zeros_like(y)), t.passes)
        return y * self.std + self.mean

    @staticmethod
    def _solve(made: Made, y: Tensor, params: tuple[Tensor, Tensor], passes: int) -> tuple[Tensor, Tensor]:
        """Invert one layer from a first guess of its parameters: ``passes`` fixed-point sweeps."""
        shift, log_scale = params
        x = (y - shift) / log_scale.exp()
        for _ in range(passes - 1):
            shift, log_scale = TupleFlow.affine(made, x)
            x = (y - shift) / log_scale.exp()
        return x, log_scale

    def decode_near(self, u: Tensor, trace: list[tuple[Tensor, Tensor]], passes: int) -> tuple[Tensor, Tensor]:
        r"""``x = F^{-1}(u)`` started from a known point, and :math:`\log p(x)` for free.

        When ``trace`` came from a tuple that agrees with the answer on a set of variables
        closed under parents (the s and a of ``F(s, a, s, 0)``), each layer's inverse only has to
        solve the remaining variables' generations: ``passes`` of them instead of the whole DAG's,
        and its first pass reuses the trace's parameters. The last pass's affine parameters are
        exact for every variable (each one's parents were already solved), so their log-scales
        give the forward log-determinant, and the data-space log density needs no extra pass.
        """
        y = u
        ladj = torch.zeros(u.shape[:-1], device=u.device)
        for made, params in zip(reversed(self.layer_weights()), reversed(trace), strict=True):
            y, log_scale = self._solve(made, y, params, passes)
            ladj = ladj + log_scale.sum(-1)
        log_p = self.flow().base.log_prob(u) + ladj - torch.log(self.std).sum()
        return y * self.std + self.mean, log_p

    def log_prob_standardized(self, z: Tensor) -> Tensor:
        return self.flow().log_prob(z)

    def log_prob(self, x: Tensor) -> Tensor:
        """Data-space log density, shape (B,)."""
        return self.flow().log_prob(self.standardize(x)) - torch.log(self.std).sum()

    def to_checkpoint(self) -> dict[str, Any]:
        state = {k: v.detach().cpu() for k, v in self.state_dict().items()}
        return {"flow_config": dict(self.config), "flow_state": state,
                "adjacency": None if self.adjacency is None else self.adjacency.cpu()}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> TupleFlow:
        cfg = dict(blob["flow_config"])
        cfg.pop("causal", None)
        flow = cls(adjacency=blob.get("adjacency"), **cfg)
        flow.load_state_dict(blob["flow_state"])
        return flow
