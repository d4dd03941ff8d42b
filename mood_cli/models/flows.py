r"""Causal normalizing flows over transition tuples ``x = (s, a, s', r)``.

:class:`TupleFlow` is a masked autoregressive flow (zuko's MAF, affine transforms) on
standardised tuples ``z = (x - mu) / sigma``. With a causal graph, every layer uses the
graph's adjacency ``A`` (``A[i, j]``: ``x_j`` is a parent of ``x_i``), so the whole flow's
Jacobian :math:`\partial u_i / \partial x_j` is zero unless there is a directed path
``j -> i`` in the DAG, and the inverse needs one pass per topological generation. MOOD-RL
masks it with the complete time-ordered DAG (:mod:`mood_cli.graphs.complete`); with no
adjacency at all the layers alternate the natural and the reversed variable order (an ablation).

``target="delta"`` shears the next state inside the flow, :math:`y = (s, a, s' - s, r)`, before
standardising, :math:`z = (y - \mu) / \sigma`: a unit Jacobian, so the density is unchanged and
every method still takes and returns data-space tuples ``x``; the perturbed tuple ``(s, a, s, 0)``
is ``(s, a, 0, 0)`` inside. The density is reported in data space,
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
from functools import partial
from typing import Any

import torch
import zuko
from torch import Tensor, nn
from zuko.flows.autoregressive import MaskedAutoregressiveTransform
from zuko.transforms import MonotonicAffineTransform

from mood_cli.models.layers import ACTIVATIONS

__all__ = ["TupleFlow", "TARGETS", "MIN_SLOPE"]

TARGETS = ("next", "delta")  # what the flow models of the next state: s' itself, or d = s' - s

MIN_SLOPE = 1e-3  # zuko MonotonicAffineTransform's default minimum slope
Made = list[tuple[Tensor, Tensor, nn.Module | None]]  # one layer's MADE: (W * mask, b, activation) per linear


class TupleFlow(nn.Module):
    """A MAF over standardised tuples, optionally masked by a causal adjacency matrix."""

    def __init__(self, features: int, adjacency: Tensor | None = None, transforms: int = 5,
                 hidden: Sequence[int] = (64, 64, 64), activation: str = "elu",
                 mean: Tensor | None = None, std: Tensor | None = None, target: str = "next",
                 obs_dim: int | None = None, min_slope: float = MIN_SLOPE) -> None:
        super().__init__()
        if target not in TARGETS:
            raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
        if not 0 < min_slope < 1:
            raise ValueError(f"min_slope must lie in (0, 1), got {min_slope}")
        if target == "delta" and (obs_dim is None or 2 * obs_dim >= features):
            raise ValueError("target='delta' needs obs_dim with 2 * obs_dim < features")
        self.config = {"features": features, "transforms": transforms, "hidden": list(hidden),
                       "activation": activation, "causal": adjacency is not None, "target": target,
                       "obs_dim": obs_dim, "min_slope": min_slope}
        #: |log min_slope|: every layer's log-scale lies in (-log_slope, log_slope) (:meth:`affine`)
        self.log_slope = abs(math.log(min_slope))
        self.target, self.obs_dim = target, obs_dim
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
            layers.append(MaskedAutoregressiveTransform(
                features, hidden_features=tuple(hidden), activation=act,
                univariate=partial(MonotonicAffineTransform, slope=min_slope), **kw))
        base = zuko.lazy.UnconditionalDistribution(
            zuko.distributions.DiagNormal, torch.zeros(features), torch.ones(features), buffer=True)
        self.flow = zuko.lazy.Flow(layers, base)
        self._weights_cache: tuple[tuple, list] | None = None

    @property
    def passes(self) -> int:
        """Sequential passes one layer's inverse costs (generations of the DAG, or D)."""
        return int(self.flow.transform.transforms[0].passes)

    def shear(self, x: Tensor) -> Tensor:
        """Data-space tuple -> the flow's variables: ``(s, a, s' - s, r)`` for ``target="delta"``."""
        if self.target == "next":
            return x
        n = self.obs_dim
        return torch.cat([x[:, :-n - 1], x[:, -n - 1:-1] - x[:, :n], x[:, -1:]], dim=1)

    def unshear(self, y: Tensor) -> Tensor:
        """The inverse of :meth:`shear`."""
        if self.target == "next":
            return y
        n = self.obs_dim
        return torch.cat([y[:, :-n - 1], y[:, -n - 1:-1] + y[:, :n], y[:, -1:]], dim=1)

    def standardize(self, x: Tensor) -> Tensor:
        """``z = (shear(x) - mu) / sigma``; ``mean``/``std`` are the statistics of ``shear(x)``."""
        return (self.shear(x) - self.mean) / self.std

    def destandardize(self, z: Tensor) -> Tensor:
        return self.unshear(z * self.std + self.mean)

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
        if torch.is_grad_enabled() or torch.compiler.is_compiling():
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

    def affine(self, made: Made, z: Tensor) -> tuple[Tensor, Tensor]:
        r"""One layer's affine parameters at ``z``: shift ``b`` and log-scale ``l``.

        zuko's :class:`MonotonicAffineTransform` bounds the raw scale ``a`` as
        :math:`l = a / (1 + |a| / |\log \text{slope}|)` (``min_slope``, zuko's default ``1e-3``), so the
        forward is ``y = z e^l + b`` and the inverse ``z = (y - b) / e^l``: each layer's inverse can
        multiply a deviation by at most ``1 / min_slope``.
        """
        h = z
        for w, b, act in made:
            h = torch.addmm(b, h, w.t())
            if act is not None:
                h = act(h)
        shift, a = h.chunk(2, dim=-1)
        return shift, a / (1 + a.abs() / self.log_slope)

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
        return self.destandardize(y)

    def _solve(self, made: Made, y: Tensor, params: tuple[Tensor, Tensor], passes: int) -> tuple[Tensor, Tensor]:
        """Invert one layer from a first guess of its parameters: ``passes`` fixed-point sweeps."""
        shift, log_scale = params
        x = (y - shift) / log_scale.exp()
        for _ in range(passes - 1):
            shift, log_scale = self.affine(made, x)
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
        x, parts = self.decode_near_parts(u, trace, passes)
        return x, parts.sum(-1)

    def decode_near_parts(self, u: Tensor, trace: list[tuple[Tensor, Tensor]],
                          passes: int) -> tuple[Tensor, Tensor]:
        """:meth:`decode_near` with the log density split per coordinate, shape (B, D) (see :meth:`log_prob_parts`)."""
        y = u
        ladj = torch.zeros_like(u)
        for made, params in zip(reversed(self.layer_weights()), reversed(trace), strict=True):
            y, log_scale = self._solve(made, y, params, passes)
            ladj = ladj + log_scale
        return self.destandardize(y), self._parts(u, ladj)

    def _parts(self, u: Tensor, ladj: Tensor) -> Tensor:
        return -0.5 * u ** 2 - 0.5 * math.log(2 * math.pi) + ladj - torch.log(self.std)

    def log_prob_parts(self, x: Tensor) -> Tensor:
        r"""The data-space log density split per coordinate, shape (B, D), summing to :meth:`log_prob`:

        .. math:: c_i = \log \mathcal N(u_i; 0, 1) + \sum_{\text{layers}} l_i - \log \sigma_i

        For a set of variables closed under parents (``s``, or ``s`` and ``a``, under a time-ordered
        DAG), the sum of its ``c_i`` is its marginal log density, e.g. :math:`\log p(s, a)`, so
        :math:`\log p(s', r \mid s, a) = \log p(x) - \log p(s, a)` comes from the same pass.
        """
        u, trace = self.encode_trace(x)
        return self._parts(u, sum(ls for _, ls in trace))

    def log_prob_standardized(self, z: Tensor) -> Tensor:
        return self.flow().log_prob(z)

    def log_prob(self, x: Tensor) -> Tensor:
        """Data-space log density, shape (B,) (the shear has a unit Jacobian)."""
        return self.flow().log_prob(self.standardize(x)) - torch.log(self.std).sum()

    def to_checkpoint(self) -> dict[str, Any]:
        state = {k: v.detach().cpu() for k, v in self.state_dict().items()}
        return {"flow_config": dict(self.config), "flow_state": state,
                "adjacency": None if self.adjacency is None else self.adjacency.cpu()}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> TupleFlow:
        cfg = dict(blob["flow_config"])  # written before the target existed: it modelled s' itself
        cfg.pop("causal", None)
        flow = cls(adjacency=blob.get("adjacency"), **cfg)
        flow.load_state_dict(blob["flow_state"])
        return flow
