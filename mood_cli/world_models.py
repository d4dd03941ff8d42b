r"""World models: one batched interface ``step(s, a) -> (s', r, done, log_p)``.

Every model (the causal flow of MOOD-CRL and each baseline) implements
:meth:`WorldModel.predict`; :meth:`WorldModel.step` adds the env's termination rule
applied to the predicted next state. :class:`ModelEnv` turns a world into a
:class:`~mood_cli.rollouts.BatchEnv` (start states from the data, log-likelihood
truncation, time limit), so the policy algorithms never know which model they run in.

MOOD-CRL's prediction (paper eq. 1), with ``F`` the flow and ``G`` the base-space mapper:

.. math:: \hat x = F^{-1}\big(G(F(s, a, s, 0))\big), \qquad \log p = \log p_F(\hat x)

Because ``s`` and ``a`` have no parents among ``s'`` and ``r``, their base coordinates
are equal in ``F(s, a, s', r)`` and ``F(s, a, s, 0)``; ``G`` predicts only the ``s'`` and
``r`` coordinates and passes ``u_s, u_a`` through, so the inverse conditions on the true
``s, a``. For a flow without that structure (no graph) ``G`` maps all coordinates.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import torch
from torch import Tensor, nn

from .environments import terminated_by
from .flows import TupleFlow
from .policies import mlp
from .rollouts import StepResult

__all__ = ["WorldModel", "FlowWorld", "ModelEnv", "world_from_checkpoint", "WORLD_KINDS", "Mapper", "EXPLODED",
           "usable"]


class WorldModel(nn.Module):
    """Base class: subclasses implement :meth:`predict` and checkpoint (de)serialisation."""

    kind: ClassVar[str] = "base"

    def __init__(self, facts: dict[str, Any]) -> None:
        super().__init__()
        self.generator: torch.Generator | None = None  # for sampling models; set by the env on reset
        self.facts = dict(facts)  # env_id, obs_dim, act_dim, action bounds, termination, max_steps
        self.obs_dim, self.act_dim = int(facts["obs_dim"]), int(facts["act_dim"])

    def predict(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(s', r, log_p) for a batch; log_p is +inf for models without a density."""
        raise NotImplementedError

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
        from .flows import standardization

        (im, isd), (om, osd) = standardization(inputs), standardization(targets)
        return {"in_mean": im, "in_std": isd, "out_mean": om, "out_std": osd}

    def predict_mean(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The model's point prediction (no sampling, no reward penalty), for one-step errors."""
        return self.predict(s, a)

    @torch.no_grad()
    def step(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        nxt, r, logp = self.predict(s, a)
        return nxt, r, terminated_by(self.facts["termination"], nxt), logp

    def to_checkpoint(self) -> dict[str, Any]:
        raise NotImplementedError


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
    A = adjacency[first:, first:].clone()
    A.fill_diagonal_(False)
    remaining = torch.ones(len(A), dtype=torch.bool)
    gens = 0
    while remaining.any():
        ready = remaining & ~(A[:, remaining].any(1))
        remaining &= ~ready
        gens += 1
    return gens


class FlowWorld(WorldModel):
    """MOOD-CRL (causal flow) and MOOD-RL (flow without graph): ``F^{-1}(G(F(s, a, s, 0)))``."""

    kind = "flow"

    def __init__(self, facts: dict[str, Any], flow: TupleFlow, mapper: Mapper) -> None:
        super().__init__(facts)
        self.flow, self.mapper = flow, mapper
        n, m = self.obs_dim, self.act_dim
        # With pass-through of u_s, u_a, the inverse only solves the generations of the (s', r) block.
        self.passes = output_generations(flow.adjacency, n + m) if flow.adjacency is not None else None

    def predict(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        n, m = self.obs_dim, self.act_dim
        if self.passes is not None and len(self.mapper.config["outputs"]) == self.flow.config["features"] - n - m:
            u_tilde, trace = self.flow.encode_trace(perturbed(s, a))
            x_hat, log_p = self.flow.decode_near(self.mapper(u_tilde), trace, self.passes)
        else:
            x_hat = self.flow.decode(self.mapper(self.flow.encode(perturbed(s, a))))
            log_p = self.flow.log_prob(x_hat)
        return x_hat[:, n + m:2 * n + m], x_hat[:, -1], log_p

    def to_checkpoint(self) -> dict[str, Any]:
        return {"world_kind": self.kind, "facts": self.facts, **self.flow.to_checkpoint(),
                "mapper_config": dict(self.mapper.config),
                "mapper_state": {k: v.detach().cpu() for k, v in self.mapper.state_dict().items()}}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> FlowWorld:
        mapper = Mapper(**blob["mapper_config"])
        mapper.load_state_dict(blob["mapper_state"])
        return cls(blob["facts"], TupleFlow.from_checkpoint(blob), mapper)


WORLD_KINDS: dict[str, type[WorldModel]] = {"flow": FlowWorld}


def world_from_checkpoint(blob: dict[str, Any]) -> WorldModel:
    """Rebuild any world model from its checkpoint dictionary (no flags needed)."""
    from . import mlp_world, mopo  # noqa: F401  (they register their kinds)

    return WORLD_KINDS[blob["world_kind"]].from_checkpoint(blob)


EXPLODED = 1e6  # a predicted |s'| or |r| above this is treated like a non-finite one


def usable(nxt: Tensor, r: Tensor) -> Tensor:
    """(B,) bool: the prediction is finite and not exploded.

    The inverse of a flow far outside its data can reach 1e16; no MuJoCo state or reward is near
    ``EXPLODED``, and squaring such values overflows float32 losses.
    """
    return (nxt.abs() <= EXPLODED).all(1) & (r.abs() <= EXPLODED)


class ModelEnv:
    """A learned world as a :class:`~mood_cli.rollouts.BatchEnv`.

    Episodes start from states drawn from the data set's episode starts. A step is
    truncated (not terminated) when its log-likelihood is below ``threshold`` or when
    the model returns a non-finite or exploded value (above ``EXPLODED``); such a prediction
    is replaced by the current state and zero reward so it cannot poison the policy gradient.
    """

    def __init__(self, world: WorldModel, start_states: Tensor, threshold: float = float("-inf"),
                 max_steps: int | None = None, device: torch.device | str = "cpu") -> None:
        self.world = world.to(device).eval()
        self.device = torch.device(device)
        self.starts = start_states.float().to(device)
        self.threshold = float(threshold)
        self.obs_dim, self.act_dim = world.obs_dim, world.act_dim
        self.action_low = torch.tensor(world.facts["action_low"], device=device)
        self.action_high = torch.tensor(world.facts["action_high"], device=device)
        self.max_steps = int(max_steps or world.facts["max_steps"])
        self.state = torch.zeros(0, self.obs_dim, device=device)

    def reset(self, n: int, seed: int) -> Tensor:
        gen = torch.Generator().manual_seed(seed)
        pick = torch.randint(len(self.starts), (n,), generator=gen).to(self.device)
        self.world.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.state = self.starts[pick].clone()
        return self.state.clone()

    @torch.no_grad()
    def step(self, idx: Tensor, actions: Tensor) -> StepResult:
        s = self.state[idx]
        nxt, r, done, logp = self.world.step(s, actions.to(self.device))
        bad = ~usable(nxt, r) | torch.isnan(logp)
        nxt = torch.where(bad[:, None], s, nxt)
        r = torch.where(bad, torch.zeros_like(r), r)
        ood = bad | (logp < self.threshold)
        done = done & ~bad
        self.state[idx] = nxt
        return StepResult(obs=nxt, reward=r, terminated=done, truncated=ood & ~done, ood=ood & ~done, log_p=logp)
