"""What the offline actor-critic agents (IQL, TD3+BC, CQL) share: the data set as tensors, a critic ensemble
evaluated as one batched network, Polyak averaging, and the gradient-step loop with its statistics and state.

Each agent is a :class:`OfflineLearner` whose :meth:`~OfflineLearner.update` takes one gradient step on a
minibatch and returns its statistics as tensors; :meth:`~OfflineLearner.train` draws the minibatches from the
stage's generator and averages each statistic over the steps that produced it (TD3+BC's actor statistics come
from every ``policy_delay``-th step only), reading the values back from the device once per call, not per step.

States are standardised with the data's mean and standard deviation plus ``1e-3`` (TD3+BC's Sec. 5; CORL
does the same for IQL and CQL). The statistics are written into the policy's normaliser, so that the saved
policy standardises as it was trained, and the data's states are standardised once, through that normaliser:
``policy.mu(s)`` on them is ``policy.mean_action(obs)``. Actions live in the policy's normalised space
``[-1, 1]`` (:mod:`mood_cli.agents.policy`), so an action scale of 1 multiplies TD3+BC's noise.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import torch
from torch import Tensor, nn

from mood_cli.agents.policy import GaussianPolicy
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import TransitionData

__all__ = ["Batch", "ReplayData", "Ensemble", "polyak", "OfflineLearner", "STATE_EPS", "make_actor", "adam"]

#: added to the data's state standard deviation (TD3+BC's normalisation)
STATE_EPS = 1e-3


def make_actor(data: TransitionData, action_low: list[float], action_high: list[float], hidden: tuple[int, ...],
               log_std: float = -0.5) -> GaussianPolicy:
    """The actor of an offline agent: a ReLU policy whose mean ends in tanh, sized for ``data``."""
    return GaussianPolicy(data.obs_dim, data.act_dim, action_low, action_high, hidden, "relu", log_std, squash=True)


class Batch(NamedTuple):
    """A minibatch: standardised states, normalised actions, rewards, next states, terminal flags (float)."""

    s: Tensor
    a: Tensor
    r: Tensor
    s2: Tensor
    done: Tensor


class ReplayData:
    """The data set's transitions as tensors on ``device``, states standardised through ``policy.norm``."""

    def __init__(self, data: TransitionData, policy: GaussianPolicy, device: torch.device,
                 reward_scale: float = 1.0) -> None:
        t = {k: torch.as_tensor(getattr(data, k), dtype=torch.float32, device=device) for k in
             ("observations", "actions", "rewards", "next_observations", "terminals")}
        obs = t["observations"]
        std = obs.std(0, unbiased=False) + STATE_EPS
        with torch.no_grad():
            policy.norm.mean.copy_(obs.mean(0))
            policy.norm.var.copy_(std**2 - 1e-8)  # the normaliser divides by sqrt(var + 1e-8): by std
            policy.norm.count.fill_(float(len(data)))
            self.s, self.s2 = policy.norm(obs), policy.norm(t["next_observations"])
        low, high = policy.low.to(device), policy.high.to(device)
        self.a = (2 * (t["actions"] - low) / (high - low) - 1).clamp(-1, 1)
        self.r = t["rewards"] * reward_scale
        self.done = t["terminals"]
        self.device = device

    def __len__(self) -> int:
        return int(self.r.shape[0])

    def sample(self, n: int, gen: torch.Generator) -> Batch:
        """``n`` transitions drawn uniformly with replacement on ``gen`` (a CPU generator)."""
        i = torch.randint(len(self), (n,), generator=gen).to(self.device)
        return Batch(self.s[i], self.a[i], self.r[i], self.s2[i], self.done[i])


class Ensemble(nn.Module):
    """``n`` ReLU MLPs of one shape as one batched network (a ``baddbmm`` per layer for all members).

    ``forward(x)`` maps ``x`` of shape (B, inp), shared by the members, or (n, B, inp) to (n, B, out). Each
    member is initialised as ``nn.Linear`` initialises a layer: weights and biases uniform in
    ``+-1/sqrt(fan_in)``.
    """

    def __init__(self, n: int, inp: int, out: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        sizes = [inp, *hidden, out]
        self.n = n
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(a)
            self.weights.append(nn.Parameter(torch.empty(n, a, b).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(n, 1, b).uniform_(-bound, bound)))

    def forward(self, x: Tensor, members: int | None = None) -> Tensor:
        """The first ``members`` members' outputs (default: all)."""
        k = self.n if members is None else members
        if x.dim() == 2:
            x = x.expand(k, *x.shape)
        last = len(self.weights) - 1
        for j, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b[:k], x, w[:k])
            if j < last:
                x = torch.relu(x)
        return x


def adam(params: Any, lr: float) -> torch.optim.Adam:
    """Adam with its fused kernel (one pass over every parameter per step; on the CPU too)."""
    return torch.optim.Adam(params, lr=lr, fused=True)


@torch.no_grad()
def polyak(target: nn.Module, source: nn.Module, tau: float) -> None:
    """``target <- (1 - tau) target + tau source``, parameter by parameter."""
    torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


class OfflineLearner:
    """The gradient-step loop and checkpointing shared by the offline actor-critic agents.

    A subclass sets ``name``, ``stat_keys``, the attributes its :meth:`state_dict` saves (``saved``: modules,
    optimisers and tensors), and implements :meth:`update`. ``steps`` counts the gradient steps taken.
    """

    name: str
    stat_keys: tuple[str, ...]
    saved: tuple[str, ...]
    config: Any
    policy: GaussianPolicy
    data: ReplayData

    def __init__(self, config: Any, device: torch.device | str, total_steps: int) -> None:
        self.config, self.device, self.total_steps = config, torch.device(device), total_steps
        self.steps = 0

    def update(self, batch: Batch, gen: torch.Generator) -> dict[str, Tensor]:
        """One gradient step on ``batch``; its statistics (0-d tensors, any subset of ``stat_keys``)."""
        raise NotImplementedError

    def normal(self, shape: tuple[int, ...], gen: torch.Generator) -> Tensor:
        """Standard normal noise drawn on ``gen``, on the agent's device."""
        return torch.randn(shape, generator=gen).to(self.device)

    def train(self, steps: int, gen: torch.Generator) -> dict[str, float]:
        """``steps`` gradient steps; each statistic's mean over the steps that reported it (NaN: none did)."""
        sums: dict[str, Tensor] = {}
        counts: dict[str, int] = {}
        for _ in range(steps):
            stats = self.update(self.data.sample(self.config.batch_size, gen), gen)
            self.steps += 1
            for k, v in stats.items():
                v = v.detach()
                sums[k] = sums[k] + v if k in sums else v
                counts[k] = counts.get(k, 0) + 1
        keys = list(sums)
        values = torch.stack([sums[k].float() for k in keys]).tolist() if keys else []
        out = dict.fromkeys(self.stat_keys, float("nan"))
        out.update({k: v / counts[k] for k, v in zip(keys, values, strict=True)})
        for k, v in out.items():
            if k.endswith("loss") and k in sums and not math.isfinite(v):
                raise MoodError(f"{self.name} diverged after {self.steps} gradient steps ({k} = {v}): "
                                "lower the learning rate")
        return out

    def state_dict(self) -> dict:
        state: dict[str, Any] = {"steps": self.steps}
        for name in self.saved:
            obj = getattr(self, name)
            state[name] = obj.detach().clone() if isinstance(obj, Tensor) else obj.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        self.steps = int(state["steps"])
        for name in self.saved:
            obj = getattr(self, name)
            if isinstance(obj, Tensor):
                with torch.no_grad():
                    obj.copy_(state[name])
            else:
                obj.load_state_dict(state[name])
