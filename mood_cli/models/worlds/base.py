"""The world-model interface: one batched ``step(s, a) -> (s', r, done, log_p)`` for every model.

Every model (the causal flow of MOOD-CRL and each baseline) implements
:meth:`WorldModel.predict`; :meth:`WorldModel.step` adds the env's termination rule
applied to the predicted next state, or the rule learned from the data
(:mod:`mood_cli.models.termination`) where the world holds one.
"""

from __future__ import annotations

from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from mood_cli.core.errors import MoodError
from mood_cli.envs.specs import TerminationRule
from mood_cli.models.layers import standardization
from mood_cli.models.termination import TerminationClassifier

__all__ = ["WorldModel", "EXPLODED", "usable", "StateBox"]


class WorldModel(nn.Module):
    """Base class: subclasses implement :meth:`predict` and checkpoint (de)serialisation."""

    kind: ClassVar[str] = "base"

    def __init__(self, facts: dict[str, Any]) -> None:
        super().__init__()
        self.generator: torch.Generator | None = None  # a sampling model's generator for predict()
        self.facts = dict(facts)  # env_id, obs_dim, act_dim, action bounds, termination, max_steps
        self.obs_dim, self.act_dim = int(facts["obs_dim"]), int(facts["act_dim"])
        self.termination_model: TerminationClassifier | None = None  # a learned rule (world_from_checkpoint)
        self.rule = TerminationRule(self.facts.get("termination") or [])  # facts["termination"], as tensors
        self.box: StateBox | None = None  # the support box of fit-mapper --state-box (world_from_checkpoint)

    def predict(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(s', r, log_p) for a batch; log_p is +inf for models without a density."""
        raise NotImplementedError

    def predict_factors(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:
        """(s', r, log_p, factors): ``factors`` (B, 3) are log p(s), log p(a | s) and log p(s', r | s, a)
        where the model's density separates that way, else None."""
        return (*self.predict(s, a), None)

    def draw(self, n: int, generator: torch.Generator | None) -> tuple[Tensor, ...]:
        """The random numbers a step of ``n`` rows samples with (none for a deterministic model).

        A sampling model draws all its randomness here, row by row, so that steps of several
        envs with their own generators can share one batched :meth:`predict_drawn`.
        """
        return ()

    def predict_drawn(self, s: Tensor, a: Tensor, drawn: tuple[Tensor, ...]) -> tuple[Tensor, Tensor, Tensor,
                                                                                      Tensor | None]:
        """:meth:`predict_factors` with the step's random numbers given (:meth:`draw`'s, row by row)."""
        return self.predict_factors(s, a)

    def register_io_stats(self, stats: dict[str, Tensor] | None = None) -> None:
        """Buffers standardising the (s, a) inputs and (s' - s, r) targets of a regression world."""
        n, m = self.obs_dim, self.act_dim
        for k, size in (("in_mean", n + m), ("out_mean", n + 1)):
            self.register_buffer(k, torch.zeros(size))
            self.register_buffer(k.replace("mean", "std"), torch.ones(size))
        if stats is not None:
            self.set_io_stats(stats)

    def set_io_stats(self, stats: dict[str, Tensor]) -> None:
        for k, v in stats.items():
            getattr(self, k).copy_(v)

    @staticmethod
    def io_statistics(inputs: Tensor, targets: Tensor) -> dict[str, Tensor]:
        (im, isd), (om, osd) = standardization(inputs), standardization(targets)
        return {"in_mean": im, "in_std": isd, "out_mean": om, "out_std": osd}

    def predict_mean(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The model's point prediction (no sampling, no reward penalty), for one-step errors."""
        return self.predict(s, a)

    def interventional(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The interventional answer to ``do(s = s*, a = a*)``: the point prediction from ``(s*, a*)``."""
        return self.predict_mean(s, a)

    def counterfactual(self, s: Tensor, a: Tensor, s_next: Tensor, r: Tensor,
                       do: dict[int, Tensor | float]) -> tuple[Tensor, Tensor, Tensor]:
        """The counterfactual ``(s'*, r*, log p)`` of factual tuples under ``do`` (variable index -> value).

        Only a world with an invertible model of the whole tuple can abduct the factual noise.
        """
        raise MoodError(f"a {self.kind} world cannot answer counterfactual queries (it has no invertible model "
                        "of the tuple to abduct the noise from): ask the interventional query, or use a flow world")

    def rule_changed(self) -> None:
        """Rebuild :attr:`rule` from ``facts["termination"]`` after it was settled in place (fit-mapper)."""
        self.rule = TerminationRule(self.facts.get("termination") or []).to(self.rule.dims.device)

    @torch.no_grad()
    def terminated(self, nxt: Tensor) -> Tensor:
        """The env's termination rule on predicted next states, or the learned one where the world holds it."""
        done = self.rule(nxt)
        if self.termination_model is not None:
            done |= self.termination_model.terminated(nxt)
        return done

    def step(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        nxt, r, logp = self.predict(s, a)
        return nxt, r, self.terminated(nxt), logp

    def usable(self, nxt: Tensor, r: Tensor) -> Tensor:
        """(B,) bool: the prediction is finite, not exploded and, where the world has a :class:`StateBox`,
        inside it (a ModelEnv cuts any other step as out of distribution)."""
        ok = usable(nxt, r)
        return ok if self.box is None else ok & self.box.inside(nxt)

    def to_checkpoint(self) -> dict[str, Any]:
        raise NotImplementedError


EXPLODED = 1e6  # a predicted |s'| or |r| above this is treated like a non-finite one


def usable(nxt: Tensor, r: Tensor) -> Tensor:
    """(B,) bool: the prediction is finite and not exploded.

    The inverse of a flow far outside its data can reach 1e16; no MuJoCo state or reward is near
    ``EXPLODED``, and squaring such values overflows float32 losses.
    """
    return (nxt.abs() <= EXPLODED).all(1) & (r.abs() <= EXPLODED)


class StateBox(nn.Module):
    r"""The support box of a world: the training split's range of next states, widened on each side by
    ``margin`` times that range,

    .. math:: \text{low}_i = \min_t s'_{t,i} - m\,(\max_t s'_{t,i} - \min_t s'_{t,i}), \qquad
              \text{high}_i = \max_t s'_{t,i} + m\,(\max_t s'_{t,i} - \min_t s'_{t,i}).

    A predicted next state outside it is no prediction the data supports: a flow's inverse off its data
    can amplify a deviation many times over (``docs/model_accuracy.md``), so a ModelEnv step that leaves the
    box is cut as out of distribution, as a step with ``log p < c`` is, and ``eval-model`` counts it unusable.
    The bounds are float32 buffers that move with the world, not part of its state dict.
    """

    def __init__(self, low: Tensor, high: Tensor, margin: float) -> None:
        super().__init__()
        self.margin = float(margin)
        self.register_buffer("low", torch.as_tensor(low, dtype=torch.float32), persistent=False)
        self.register_buffer("high", torch.as_tensor(high, dtype=torch.float32), persistent=False)

    @classmethod
    def from_data(cls, next_obs: Any, margin: float) -> StateBox:
        """The box of a split's next states (an array or tensor of shape (rows, |s|))."""
        x = torch.as_tensor(next_obs, dtype=torch.float64)
        lo, hi = x.amin(0), x.amax(0)
        width = hi - lo
        return cls((lo - margin * width).float(), (hi + margin * width).float(), margin)

    def inside(self, nxt: Tensor) -> Tensor:
        """(B,) bool: every dimension within its bounds (False for NaN)."""
        return ((nxt >= self.low) & (nxt <= self.high)).all(-1)

    def to_checkpoint(self) -> dict[str, Any]:
        return {"margin": self.margin, "low": self.low.cpu().tolist(), "high": self.high.cpu().tolist()}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> StateBox:
        return cls(torch.tensor(blob["low"]), torch.tensor(blob["high"]), blob["margin"])
