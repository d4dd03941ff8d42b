r"""How a world's step runs: eager torch, numba kernels (``fused``) or ``torch.compile`` (``compiled``), and
``auto``, the default, which picks the fastest one that is correct for the world, the device and the batch.

Every place that steps a world (``train-policy`` through :class:`~mood_cli.models.worlds.model_env.ModelEnv`,
the gymnasium env ``mood/World-v0``, ``eval-model``'s open-loop rollouts) takes one ``step`` option, one of
:data:`STEP_KINDS`, and resolves it with :func:`choose_step` into the kind that runs and the reason:

- ``eager``: the world's own torch ``predict``; any world, any device.
- ``fused``: a flow world with a masked flow (MOOD-CRL, MOOD-RL) on the CPU, its encode and inverse in numba
  kernels (:mod:`mood_cli.models.fused`) for calls of up to ``FUSED_MAX_ROWS`` rows, the eager step above
  that (where eager torch is as fast). Within ~1e-6 relative of eager, not bit for bit; deterministic: a
  row's result depends on neither the thread count nor the batch's other rows.
- ``compiled``: ``torch.compile`` per padded batch size (:mod:`mood_cli.models.compiled`): about ten seconds
  of compiling per batch-size bucket and a C++ compiler, within ~1e-6 of eager.
- ``auto``: ``fused`` where it applies (CPU, a masked flow world, numba installed), else ``eager``. Never
  ``compiled``: at the batches ``fused`` covers it is the slower of the two, and above them its compile time
  (a rollout's shrinking batch visits up to seven buckets) costs more than the step saves in a policy run of
  the workflow's budgets (``docs/benchmarks.md``).

The step kind that ran is part of a run's record (``config.yaml``'s ``step_used``, a policy checkpoint's
``world_step``): the same seed, thread count, CPU kind and step kind give the same bits.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

from mood_cli.core.errors import MoodError
from mood_cli.models.compiled import RowCompiled
from mood_cli.models.fused import FUSED_MAX_ROWS, FusedFlowStep, fused_available
from mood_cli.models.worlds.base import WorldModel

__all__ = ["STEP_KINDS", "StepChoice", "choose_step", "world_predictor", "point_predictor"]

STEP_KINDS = ("auto", "eager", "fused", "compiled")

#: ``(s, a, *drawn) -> (s', r, log p, factors, usable, terminated)``: a step's prediction and its checks
Predictor = Callable[..., tuple[Tensor | None, ...]]


@dataclass(frozen=True)
class StepChoice:
    """The step kind that runs (``eager``, ``fused`` or ``compiled``), why, and the fused kernels if any."""

    kind: str
    reason: str
    fused: FusedFlowStep | None = None


def choose_step(world: WorldModel, step: str = "auto", device: torch.device | str = "cpu") -> StepChoice:
    """Resolve ``step`` (one of :data:`STEP_KINDS`) for ``world`` on ``device``.

    ``auto`` falls back to ``eager`` with the reason; an explicit ``fused`` that cannot run is a
    :class:`MoodError` naming why.
    """
    if step not in STEP_KINDS:
        raise MoodError(f"unknown --step '{step}': choose one of {', '.join(STEP_KINDS)}")
    if step == "eager":
        return StepChoice("eager", "asked for (--step eager)")
    if step == "compiled":
        return StepChoice("compiled", "asked for (--step compiled)")
    why_not = _why_not_fused(world, torch.device(device))
    if why_not is None:
        return StepChoice("fused", f"{'auto: ' if step == 'auto' else ''}numba kernels up to {FUSED_MAX_ROWS} "
                                   "rows a call, eager torch above", FusedFlowStep(world))
    if step == "fused":
        raise MoodError(f"--step fused cannot run: {why_not}; use --step auto or eager")
    return StepChoice("eager", f"auto: {why_not}")


def _why_not_fused(world: WorldModel, device: torch.device) -> str | None:
    """Why the fused kernels cannot step ``world`` on ``device`` (None: they can)."""
    if device.type != "cpu":
        return f"the fused kernels run on the CPU, and the world steps on {device}"
    if not fused_available():
        return "numba is not installed (pip install numba)"
    try:
        FusedFlowStep.check(world)
    except MoodError as exc:
        return str(exc)
    return None


def _by_rows(fused: FusedFlowStep, eager: Predictor, fused_call: Callable[..., tuple]) -> Predictor:
    def predict(s: Tensor, a: Tensor, *drawn: Tensor) -> tuple[Tensor | None, ...]:
        return eager(s, a, *drawn) if len(s) > FUSED_MAX_ROWS else fused_call(s, a)

    return predict


def world_predictor(world: WorldModel, choice: StepChoice) -> Predictor:
    """A step's prediction for a batch of rows, without side effects: ``(s', r, log_p, factors, usable,
    terminated)``, each row its own (so rows of several envs can share one call), as ``choice`` runs it."""

    def eager(s: Tensor, a: Tensor, *drawn: Tensor) -> tuple[Tensor | None, ...]:
        nxt, r, logp, factors = world.predict_drawn(s, a, drawn)
        return nxt, r, logp, factors, world.usable(nxt, r), world.terminated(nxt)

    if choice.kind == "compiled":
        return RowCompiled(eager)
    if choice.kind == "fused":
        return _by_rows(choice.fused, eager, choice.fused.step)
    return eager


def point_predictor(world: WorldModel, choice: StepChoice) -> Callable[[Tensor, Tensor], tuple[Tensor, Tensor]]:
    """``(s, a) -> (s', r)``: the world's point prediction (:meth:`~WorldModel.predict_mean`: no sampling, no
    reward penalty), as ``choice`` runs it (``eval-model``'s open-loop rollouts)."""

    def eager(s: Tensor, a: Tensor) -> tuple[Tensor, Tensor]:
        nxt, r, _ = world.predict_mean(s, a)
        return nxt, r

    if choice.kind == "compiled":
        return RowCompiled(eager)
    if choice.kind == "fused":  # a flow world's prediction is its point prediction
        return _by_rows(choice.fused, eager, lambda s, a: choice.fused(s, a)[:2])
    return eager
