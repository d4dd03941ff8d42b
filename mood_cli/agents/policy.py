"""The Gaussian policy every algorithm trains, with its observation normaliser.

The policy acts in a normalised action space: ``a_raw ~ N(mu(s), sigma)`` and the env
receives ``low + (clip(a_raw, -1, 1) + 1) (high - low) / 2``. Observations are
standardised by running statistics that are saved with the weights, so a checkpoint
acts alone (:meth:`GaussianPolicy.from_checkpoint`).
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from mood_cli.models.layers import mlp

__all__ = ["RunningNorm", "GaussianPolicy", "UniformPolicy", "PolicyActor"]

class RunningNorm(nn.Module):
    """Running mean and variance (Chan et al. parallel update), applied as ``(x - mu) / sigma``."""

    def __init__(self, dim: int, clip: float = 10.0) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(1e-4))
        self.clip = clip

    @torch.no_grad()
    def update(self, x: Tensor) -> None:
        x = x.reshape(-1, x.shape[-1]).to(self.mean)
        n = x.shape[0]
        if n == 0:
            return
        mean, var = x.mean(0), x.var(0, unbiased=False)
        delta, total = mean - self.mean, self.count + n
        self.mean += delta * n / total
        self.var = (self.var * self.count + var * n + delta**2 * self.count * n / total) / total
        self.count = total

    def forward(self, x: Tensor) -> Tensor:
        return ((x - self.mean) / torch.sqrt(self.var + 1e-8)).clamp(-self.clip, self.clip)


class GaussianPolicy(nn.Module):
    """``pi(a | s) = N(mu_theta(norm(s)), diag(exp(log_std)))`` in the normalised action space.

    With ``squash`` the mean network ends in ``tanh``. The offline agents' actors are of this class, so every
    checkpoint acts alone the same way: TD3+BC's deterministic actor is the mean, CQL's tanh-Gaussian acts
    (deterministically) with ``tanh`` of its mean, its state-dependent log-std head staying with the agent.
    """

    def __init__(self, obs_dim: int, act_dim: int, action_low: Sequence[float], action_high: Sequence[float],
                 hidden: Sequence[int] = (64, 64), activation: str = "tanh", log_std: float = -0.5,
                 squash: bool = False) -> None:
        super().__init__()
        self.config = {"obs_dim": obs_dim, "act_dim": act_dim, "action_low": list(map(float, action_low)),
                       "action_high": list(map(float, action_high)), "hidden": list(hidden),
                       "activation": activation, "log_std": log_std}
        if squash:  # recorded only when set, so a checkpoint reads the same as before the option existed
            self.config["squash"] = True
        self.norm = RunningNorm(obs_dim)
        self.mu = mlp(obs_dim, act_dim, hidden, activation, out_gain=0.01)
        if squash:  # mu = tanh(last layer): the mean lies in (-1, 1) (IQL's and TD3+BC's actors; CQL's tanh(mean))
            self.mu.append(nn.Tanh())
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std)))
        self.register_buffer("low", torch.tensor(self.config["action_low"]))
        self.register_buffer("high", torch.tensor(self.config["action_high"]))

    def mean_action(self, obs: Tensor) -> Tensor:
        """``mu_theta(norm(s))``, calling each layer's ``forward`` directly.

        A rollout calls this once per step on a small batch, where ``nn.Module.__call__`` and
        building a Distribution cost more than the arithmetic; the numbers are those of
        ``self.mu(self.norm(obs))`` (the same ops in the same order).
        """
        x = self.norm.forward(obs)
        for layer in self.mu:
            x = layer.forward(x)
        return x

    def dist(self, obs: Tensor) -> torch.distributions.Normal:
        mu = self.mean_action(obs)
        # No argument validation: it costs ~10 small ops per call; a NaN policy is caught by the loss check.
        return torch.distributions.Normal(mu, self.log_std.exp().expand_as(mu), validate_args=False)

    def log_prob(self, obs: Tensor, raw: Tensor) -> Tensor:
        return self.dist(obs).log_prob(raw).sum(-1)

    def sample(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        """A draw of ``N(mu, sigma)``: ``torch.normal`` on the same tensors ``Normal.sample`` uses."""
        mu = self.mean_action(obs)
        return mu if deterministic else torch.normal(mu, self.log_std.exp().expand_as(mu))

    def to_env(self, raw: Tensor) -> Tensor:
        return self.low + (raw.clamp(-1.0, 1.0) + 1.0) * 0.5 * (self.high - self.low)

    @torch.no_grad()
    def act(self, obs: Tensor, deterministic: bool = True) -> Tensor:
        """Env-scale action for a batch of observations (what a deployed policy calls)."""
        return self.to_env(self.sample(obs, deterministic))

    def to_checkpoint(self) -> dict[str, Any]:
        return {"policy_config": dict(self.config),
                "policy_state": {k: v.detach().cpu() for k, v in self.state_dict().items()}}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> GaussianPolicy:
        policy = cls(**blob["policy_config"])
        policy.load_state_dict(blob["policy_state"])
        return policy


class UniformPolicy(nn.Module):
    """Uniformly random actions over the bounds (the 'random policy' row of the results table)."""

    def __init__(self, action_low: Tensor, action_high: Tensor, seed: int = 0) -> None:
        super().__init__()
        self.low, self.high = action_low, action_high
        self.gen = torch.Generator().manual_seed(seed)

    def sample(self, obs: Tensor, deterministic: bool = False) -> Tensor:
        return torch.rand(obs.shape[0], self.low.shape[0], generator=self.gen) * 2 - 1

    def to_env(self, raw: Tensor) -> Tensor:
        return self.low + (raw + 1.0) * 0.5 * (self.high - self.low)


class PolicyActor:
    """``policy.to_env(policy.sample(obs))`` on a numpy batch, the same float32 values bit for bit.

    Built once per rollout (the policy changes only between rollouts), it computes the rollout's
    constants once: ``sqrt(var + 1e-8)`` of the normaliser, ``exp(log_std)`` and ``high - low``, each
    the same torch op on the same values, and detaches the weights (no autograd per step). Per step
    the element-wise float32 steps run in numpy, whose IEEE add, subtract, multiply, divide, min and
    max round as torch's do: the normaliser, ``torch.normal``'s own ``eps * std + mu`` on a
    ``torch.randn`` draw of the global generator (the draw ``torch.normal`` makes, without its
    ``std >= 0`` check), and the squash to the bounds. The layers (matmuls, ``tanh``) stay in torch.
    ``deterministic=True`` acts with the mean, ``policy.to_env(policy.sample(obs, deterministic=True))``.
    """

    def __init__(self, policy: GaussianPolicy, deterministic: bool = False) -> None:
        self.deterministic = deterministic
        with torch.no_grad():
            norm = policy.norm
            self.mean = norm.mean.numpy().copy()
            self.scale = torch.sqrt(norm.var + 1e-8).numpy()
            self.clip = float(norm.clip)
            self.std = policy.log_std.exp().numpy()
            self.low, self.span = policy.low.numpy().copy(), (policy.high - policy.low).numpy()
        self.layers = [(torch._C._nn.linear, (m.weight.detach(), m.bias.detach())) if isinstance(m, torch.nn.Linear)
                       else (Tensor.tanh_, ()) if isinstance(m, torch.nn.Tanh) else (m.forward, ()) for m in policy.mu]
        self.generic = any(fn is not torch._C._nn.linear and fn is not Tensor.tanh_ for fn, _ in self.layers)

    def __call__(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # torch-allocated, as the normaliser's output was, for the first matmul
        x: Tensor = torch.empty(obs.shape, dtype=torch.float32)
        z = x.numpy()
        np.subtract(obs, self.mean, out=z)
        np.divide(z, self.scale, out=z)
        np.minimum(np.maximum(z, -self.clip, out=z), self.clip, out=z)
        with torch.no_grad() if self.generic else contextlib.nullcontext():
            for fn, args in self.layers:
                x = fn(x, *args)
        if self.deterministic:
            raw = x.numpy()
        else:
            raw = torch.randn(x.shape, dtype=x.dtype).numpy()
            raw *= self.std
            raw += x.numpy()
        act = np.minimum(np.maximum(raw, -1.0), 1.0)
        act += 1.0
        act *= 0.5
        act *= self.span
        return raw, np.add(self.low, act, out=act)
