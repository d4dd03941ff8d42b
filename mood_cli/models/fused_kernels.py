r"""numba kernels of the flow world's passes at small batches (:mod:`mood_cli.models.fused`).

Two kernels run the flow's arithmetic of one world step, row by row, in single-threaded native loops:
:func:`encode` computes :math:`\tilde u = F(s, a, s, 0)` and every layer's affine parameters (the
trace), :func:`decode` solves :math:`\hat x = F^{-1}(u)` from that trace and sums the per-coordinate
log density into the three factors. The formulas are those of
:class:`~mood_cli.models.flows.TupleFlow` (``affine``, ``encode_trace``, ``decode_near_parts``); each
matrix product accumulates in the order of its inputs (compiled without fastmath: no reassociation), so a
row's result does not depend on the CPU's vector width or on the other rows of the batch.

The weights of every layer's MADE come in one flat float32 array, each matrix transposed, ``(in, out)``,
and located by ``layout[layer, linear] = (offset of W, in, out, offset of b)`` (one array argument is
cheaper to pass per call than nested lists); activations by code (:data:`ACTIVATION_CODES`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["ACTIVATION_CODES", "encode", "decode", "check"]

#: an activation module's class name -> the kernels' code for it
ACTIVATION_CODES = {"ELU": 1, "ReLU": 2, "Tanh": 3, "LeakyReLU": 4, "SiLU": 5}

_HALF_LOG_2PI = np.float32(0.5 * math.log(2 * math.pi))
_ONE, _HALF, _ZERO, _LEAK = np.float32(1.0), np.float32(0.5), np.float32(0.0), np.float32(0.01)


@numba.njit(cache=True)
def _linear(x, wt, b, out):  # pragma: no cover - compiled
    """``out = x @ wt + b``, each output summed over the inputs in order.

    Eight inputs a sweep over the outputs, so each output is loaded and stored once for eight products
    (11-18% faster kernels than one input a sweep, ``bench/world_step.py --steps fused``); the terms are still
    added one by one in input order, so the result is bit for bit the plain loop's."""
    rows, inputs = x.shape
    outputs = wt.shape[1]
    for r in range(rows):
        o = out[r]
        for j in range(outputs):
            o[j] = _ZERO
        i = 0
        while i + 8 <= inputs:
            x0, x1, x2, x3 = x[r, i], x[r, i + 1], x[r, i + 2], x[r, i + 3]
            x4, x5, x6, x7 = x[r, i + 4], x[r, i + 5], x[r, i + 6], x[r, i + 7]
            w0, w1, w2, w3 = wt[i], wt[i + 1], wt[i + 2], wt[i + 3]
            w4, w5, w6, w7 = wt[i + 4], wt[i + 5], wt[i + 6], wt[i + 7]
            for j in range(outputs):
                o[j] = (((((((o[j] + x0 * w0[j]) + x1 * w1[j]) + x2 * w2[j]) + x3 * w3[j]) + x4 * w4[j])
                         + x5 * w5[j]) + x6 * w6[j]) + x7 * w7[j]
            i += 8
        for k in range(i, inputs):
            xi = x[r, k]
            w = wt[k]
            for j in range(outputs):
                o[j] += xi * w[j]
        for j in range(outputs):
            o[j] += b[j]


@numba.njit(cache=True)
def _activate(h, code):  # pragma: no cover - compiled
    rows, cols = h.shape
    for r in range(rows):
        for j in range(cols):
            v = h[r, j]
            if code == 1:
                h[r, j] = v if v > _ZERO else np.expm1(v)
            elif code == 2:
                h[r, j] = v if v > _ZERO else _ZERO
            elif code == 3:
                h[r, j] = np.tanh(v)
            elif code == 4:
                h[r, j] = v if v >= _ZERO else v * _LEAK
            elif code == 5:
                h[r, j] = v / (_ONE + np.exp(-v))


@numba.njit(cache=True)
def _affine(params, layout, code, z, shift, log_scale, log_slope):  # pragma: no cover - compiled
    """One layer's MADE at ``z``: shift and bounded log-scale, :math:`l = a / (1 + |a| / |\\log \\text{slope}|)`
    (``log_slope`` = |log of the flow's minimum slope|).

    ``layout`` is this layer's (linears, 4) block of the flat weights' layout."""
    h = z
    last = layout.shape[0] - 1
    for k in range(layout.shape[0]):
        w_at, n_in, n_out, b_at = layout[k, 0], layout[k, 1], layout[k, 2], layout[k, 3]
        out = np.empty((z.shape[0], n_out), np.float32)
        _linear(h, params[w_at:w_at + n_in * n_out].reshape(n_in, n_out), params[b_at:b_at + n_out], out)
        if k < last:
            _activate(out, code)
        h = out
    d = z.shape[1]
    for r in range(z.shape[0]):
        for j in range(d):
            shift[r, j] = h[r, j]
            a = h[r, d + j]
            log_scale[r, j] = a / (_ONE + abs(a) / log_slope)


@numba.njit(cache=True)
def encode(s, a, params, layout, code, mean, std, delta, log_slope):  # pragma: no cover - compiled
    """``F(s, a, s, 0)`` and its trace: ``(u~, shifts, log_scales)``, the last two (layers, rows, D)."""
    rows, n = s.shape
    m = a.shape[1]
    d = 2 * n + m + 1
    z = np.empty((rows, d), np.float32)
    for r in range(rows):
        for j in range(n):
            z[r, j] = s[r, j]
            z[r, n + m + j] = _ZERO if delta else s[r, j]  # the shear: s' - s of the perturbed tuple is 0
        for j in range(m):
            z[r, n + j] = a[r, j]
        z[r, d - 1] = _ZERO
        for j in range(d):
            z[r, j] = (z[r, j] - mean[j]) / std[j]
    layers = layout.shape[0]
    shifts = np.empty((layers, rows, d), np.float32)
    log_scales = np.empty((layers, rows, d), np.float32)
    for layer in range(layers):
        _affine(params, layout[layer], code, z, shifts[layer], log_scales[layer], log_slope)
        for r in range(rows):
            for j in range(d):
                z[r, j] = z[r, j] * np.exp(log_scales[layer, r, j]) + shifts[layer, r, j]
    return z, shifts, log_scales


@numba.njit(cache=True)
def decode(u, shifts, log_scales, params, layout, code, mean, std, n, m, passes, delta,
           log_slope):  # pragma: no cover - compiled
    """``F^{-1}(u)`` from the trace, ``passes`` sweeps a layer: ``(s', r, log p, factors (rows, 3))``."""
    rows, d = u.shape
    y = u.copy()
    ladj = np.zeros((rows, d), np.float32)
    shift = np.empty((rows, d), np.float32)
    log_scale = np.empty((rows, d), np.float32)
    x = np.empty((rows, d), np.float32)
    for layer in range(layout.shape[0] - 1, -1, -1):
        for r in range(rows):
            for j in range(d):
                log_scale[r, j] = log_scales[layer, r, j]
                x[r, j] = (y[r, j] - shifts[layer, r, j]) / np.exp(log_scale[r, j])
        for _ in range(passes - 1):
            _affine(params, layout[layer], code, x, shift, log_scale, log_slope)
            for r in range(rows):
                for j in range(d):
                    x[r, j] = (y[r, j] - shift[r, j]) / np.exp(log_scale[r, j])
        for r in range(rows):
            for j in range(d):
                y[r, j] = x[r, j]
                ladj[r, j] = ladj[r, j] + log_scale[r, j]
    nxt = np.empty((rows, n), np.float32)
    reward = np.empty(rows, np.float32)
    log_p = np.zeros(rows, np.float32)
    factors = np.zeros((rows, 3), np.float32)
    for r in range(rows):
        for j in range(d):
            part = -_HALF * u[r, j] ** 2 - _HALF_LOG_2PI + ladj[r, j] - np.log(std[j])
            factors[r, 0 if j < n else (1 if j < n + m else 2)] += part
        log_p[r] = factors[r, 0] + factors[r, 1] + factors[r, 2]
        for j in range(n):
            nxt[r, j] = y[r, n + m + j] * std[n + m + j] + mean[n + m + j]
            if delta:
                nxt[r, j] += y[r, j] * std[j] + mean[j]
        reward[r] = y[r, d - 1] * std[d - 1] + mean[d - 1]
    return nxt, reward, log_p, factors


@numba.njit(cache=True)
def check(nxt, reward, dims, low, high, exploded, box_low, box_high):  # pragma: no cover - compiled
    """The step's safety net and the env's termination rule on its prediction: ``(ok, done)`` (rows,) bool.

    ``ok``: every ``|s'_j|`` and ``|r|`` at most ``exploded`` (false for NaN) and, where ``box_low`` is not
    empty, every ``s'_j`` within ``[box_low[j], box_high[j]]``; ``done``: a non-finite ``s'`` or a bounded
    dimension ``dims[k]`` outside ``[low[k], high[k]]``, as :class:`~mood_cli.envs.specs.TerminationRule` and
    :meth:`~mood_cli.models.worlds.base.WorldModel.usable` compute them."""
    rows, n = nxt.shape
    boxed = box_low.shape[0] > 0
    ok = np.empty(rows, np.bool_)
    done = np.empty(rows, np.bool_)
    for r in range(rows):
        good, term = abs(reward[r]) <= exploded, False
        for j in range(n):
            v = nxt[r, j]
            good = good and abs(v) <= exploded
            if boxed:
                good = good and box_low[j] <= v <= box_high[j]
            term = term or not np.isfinite(v)
        for k in range(dims.shape[0]):
            v = nxt[r, dims[k]]
            term = term or v < low[k] or v > high[k]
        ok[r], done[r] = good, term
    return ok, done
