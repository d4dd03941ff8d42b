r"""The flow world's step at small batches in native code: encode and inverse in numba, the mapper in torch.

At the batch sizes a policy learner steps (one env to a few dozen episodes), a MOOD-CRL step in torch
costs the overhead of ~200 small operations (10 MADE evaluations of the encode
:math:`F(s, a, s, 0)` and the inverse, their activations and affine maps), not their arithmetic.
:class:`FusedFlowStep` runs those passes as two numba kernels (:mod:`mood_cli.models.fused_kernels`)
and the mapper ``G`` (a few 512-wide matrix products, where torch's BLAS is fastest) in between:

.. math:: \tilde u, \text{trace} = F(s, a, s, 0) \;\text{(kernel)}, \qquad
          u = G(\tilde u) \;\text{(torch)}, \qquad \hat x, \log p = F^{-1}(u \mid \text{trace}) \;\text{(kernel)}

The arithmetic is the torch path's, formula by formula, but the kernels' matrix products sum in their
inputs' order where BLAS blocks them, and ``exp``/``expm1`` come from libm, not torch's vectorised
ones: predictions agree with the torch step to about 1e-6 relative (tested), not bit for bit. The
kernels are single-threaded and compiled without fastmath: a row's result does not depend on the thread
count, the CPU's vector width or the batch's other rows.
numba compiles them on first use (a few seconds, cached on disk after).
"""

from __future__ import annotations

import importlib.util
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from mood_cli.core.errors import MoodError
from mood_cli.models.worlds.base import EXPLODED

__all__ = ["FusedFlowStep", "FUSED_MAX_ROWS", "NO_NUMBA", "fused_available"]

FUSED_MAX_ROWS = 32  # above this the torch step is as fast (bench/world_step.py --steps eager fused)
NO_NUMBA = "the fused step needs numba, which is not installed: pip install numba, or use --step eager"


def fused_available() -> bool:
    """Whether numba is installed (``pip install numba``, or the project's ``fast`` extra)."""
    return importlib.util.find_spec("numba") is not None


def _code(act: nn.Module | None, codes: dict[str, int]) -> int:
    name = type(act).__name__
    if name not in codes or (name == "LeakyReLU" and act.negative_slope != 0.01) or (
            name == "ELU" and act.alpha != 1.0):
        raise MoodError(f"the fused kernels have no kernel for the flow's activation {act!r}")
    return codes[name]


class FusedFlowStep:
    """``(s, a) -> (s', r, log p, factors)`` of a frozen flow world, for CPU batches (rows independent).

    Built once for a world that no longer trains (a :class:`~mood_cli.models.worlds.model_env.ModelEnv`'s):
    it copies the masked weights at construction.
    """

    @staticmethod
    def check(world: Any) -> None:
        """Refuse a world the kernels cannot step (one :class:`MoodError` saying why)."""
        flow, mapper = getattr(world, "flow", None), getattr(world, "mapper", None)
        if flow is None or not getattr(world, "separable", False) or mapper.tail is None:
            raise MoodError(f"the fused kernels step a flow world with a masked flow (MOOD-CRL, MOOD-RL); this "
                            f"world is {world.kind!r}{'' if flow is None else ' without one'}")
        from mood_cli.models.worlds.flow import FlowWorld

        overridden = [m for m in ("predict", "predict_factors", "predict_drawn", "terminated", "usable")
                      if getattr(type(world), m) is not getattr(FlowWorld, m)]
        if overridden:  # the kernels compute FlowWorld's own step, not a subclass's
            raise MoodError(f"the fused kernels compute the flow world's own step, and {type(world).__name__} "
                            f"overrides {', '.join(overridden)}")
        from mood_cli.models.fused_kernels import ACTIVATION_CODES

        _code(flow._masked_layers()[0][0][2], ACTIVATION_CODES)

    def __init__(self, world: Any) -> None:
        if not fused_available():
            raise MoodError(NO_NUMBA)
        self.check(world)
        from mood_cli.models import fused_kernels as k

        flow, mapper = world.flow, world.mapper
        self.kernels = k
        self.obs_dim, self.act_dim, self.passes = world.obs_dim, world.act_dim, int(world.passes)
        self.delta = flow.target == "delta"
        self.log_slope = np.float32(flow.log_slope)
        self.tail = mapper.tail
        with torch.no_grad():
            made = flow._masked_layers()
            self.code = _code(made[0][0][2], k.ACTIVATION_CODES)
            chunks, layout, at = [], [], 0
            for layer in made:
                rows = []
                for w, b, _ in layer:
                    n_out, n_in = w.shape
                    chunks += [w.detach().t().reshape(-1), b.detach()]
                    rows.append((at, n_in, n_out, at + n_in * n_out))
                    at += n_in * n_out + n_out
                layout.append(rows)
            self.params = torch.cat(chunks).float().contiguous().cpu().numpy()
            self.layout = np.asarray(layout, dtype=np.int64)
            rule, box = world.rule, world.box
            self.rule = (rule.dims.cpu().numpy(), rule.low.cpu().numpy(), rule.high.cpu().numpy())
            empty = np.zeros(0, np.float32)
            self.box = (empty, empty) if box is None else (box.low.cpu().numpy(), box.high.cpu().numpy())
            self.termination_model = world.termination_model  # a learned rule runs in torch after the kernels
            self.mean = flow.mean.detach().float().cpu().numpy().copy()
            self.std = flow.std.detach().float().cpu().numpy().copy()
            # G as in Mapper.forward, each layer's own op on detached weights (no module call): the torch path's values
            self.mapper = [(torch._C._nn.linear, (m.weight.detach(), m.bias.detach())) if isinstance(m, nn.Linear)
                           else (m.forward, ()) for m in mapper.net]

    def __call__(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        k, p, lay, code, mean, std = self.kernels, self.params, self.layout, self.code, self.mean, self.std
        u, shifts, log_scales = k.encode(s.numpy(force=True), a.numpy(force=True), p, lay, code, mean, std,
                                         self.delta, self.log_slope)
        h = torch.from_numpy(u)
        for fn, args in self.mapper:
            h = fn(h, *args)
        u[:, self.tail:] = h.numpy()  # G's answer in place: u_s, u_a pass through (h no longer reads u)
        out = k.decode(u, shifts, log_scales, p, lay, code, mean, std, self.obs_dim, self.act_dim, self.passes,
                       self.delta, self.log_slope)
        return tuple(torch.from_numpy(x) for x in out)

    def step(self, s: Tensor, a: Tensor) -> tuple[Tensor, ...]:
        """:meth:`__call__` with the checks a world step makes of its prediction, from a third kernel:
        ``(s', r, log p, factors, ok, done)`` as ``world.usable(s', r)`` and ``world.terminated(s')`` give them."""
        nxt, r, logp, factors = self(s, a)
        ok, done = self.kernels.check(nxt.numpy(), r.numpy(), *self.rule, np.float32(EXPLODED), *self.box)
        done = torch.from_numpy(done)
        if self.termination_model is not None:
            done |= self.termination_model.terminated(nxt)
        return nxt, r, logp, factors, torch.from_numpy(ok), done

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) the kernels on one row."""
        self.step(torch.zeros(1, self.obs_dim), torch.zeros(1, self.act_dim))

