"""Batched episode rollouts: the one loop every algorithm and every environment shares.

An environment (a batch of real gym envs or a learned world model) implements
:class:`BatchEnv`: ``reset(n, seed)`` starts ``n`` episodes and ``step(idx, a)`` advances
the alive ones (indices ``idx``). :func:`rollout` runs a policy until every episode has
terminated, been truncated, or reached ``max_steps``, and returns padded (T, N) tensors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import torch
from torch import Tensor

__all__ = ["StepResult", "BatchEnv", "EpisodeBatch", "rollout"]


@dataclass
class StepResult:
    """One batched step: next states, rewards, and the flags of the alive episodes."""

    obs: Tensor
    reward: Tensor
    terminated: Tensor
    truncated: Tensor
    ood: Tensor | None = None  # truncated because the model's log-likelihood fell below c
    log_p: Tensor | None = None  # the model's log-likelihood of the step (world models only)


class BatchEnv(Protocol):
    obs_dim: int
    act_dim: int
    action_low: Tensor
    action_high: Tensor
    max_steps: int

    def reset(self, n: int, seed: int) -> Tensor: ...

    def step(self, idx: Tensor, actions: Tensor) -> StepResult: ...


@dataclass
class EpisodeBatch:
    """N episodes padded to T steps; ``mask[t, n]`` says step t of episode n happened."""

    obs: Tensor          # (T, N, |s|)  s_t
    raw_actions: Tensor  # (T, N, |a|)  the policy's sample, before squashing to the bounds
    actions: Tensor      # (T, N, |a|)  the action the env received
    rewards: Tensor      # (T, N)
    next_obs: Tensor     # (T, N, |s|)
    terminated: Tensor   # (T, N) bool
    truncated: Tensor    # (T, N) bool: time limit or OOD
    ood: Tensor          # (T, N) bool: truncated by the log-likelihood threshold
    mask: Tensor         # (T, N) bool

    @property
    def n(self) -> int:
        return int(self.mask.shape[1])

    @property
    def lengths(self) -> Tensor:
        return self.mask.sum(0)

    @property
    def returns(self) -> Tensor:
        return (self.rewards * self.mask).sum(0)

    def episode_major(self, x: Tensor) -> Tensor:
        """The alive rows of a (T, N, ...) tensor, episode by episode, in time order."""
        return x.transpose(0, 1)[self.mask.T]


class Policy(Protocol):
    def sample(self, obs: Tensor, deterministic: bool = False) -> Tensor: ...

    def to_env(self, raw: Tensor) -> Tensor: ...


class _Buffers:
    """(T, N, ...) step buffers that grow by doubling, so short episodes cost short buffers."""

    def __init__(self, n: int, shapes: dict[str, tuple[tuple[int, ...], torch.dtype]], device: torch.device | str,
                 capacity: int) -> None:
        self.data = {k: torch.zeros((capacity, n, *shape), dtype=dt, device=device)
                     for k, (shape, dt) in shapes.items()}

    def ensure(self, t: int) -> None:
        cap = next(iter(self.data.values())).shape[0]
        if t >= cap:
            self.data = {k: torch.cat([v, torch.zeros_like(v)]) for k, v in self.data.items()}


@torch.no_grad()
def rollout(env: BatchEnv, policy: Policy, n: int, seed: int, deterministic: bool = False,
            device: torch.device | str = "cpu") -> EpisodeBatch:
    """Run ``n`` episodes of ``policy`` in ``env`` side by side until all have ended."""
    obs = env.reset(n, seed).to(device)
    T = env.max_steps
    d, m = obs.shape[1], env.act_dim
    f32, b8 = torch.float32, torch.bool
    buf = _Buffers(n, {"obs": ((d,), f32), "next_obs": ((d,), f32), "raw": ((m,), f32), "act": ((m,), f32),
                       "rew": ((), f32), "terminated": ((), b8), "truncated": ((), b8), "ood": ((), b8),
                       "mask": ((), b8)}, device, min(T, 64))
    alive = torch.ones(n, dtype=torch.bool, device=device)
    steps = 0
    for t in range(T):
        buf.ensure(t)
        b = buf.data
        idx = alive.nonzero().squeeze(1)
        s = obs[idx]
        raw = policy.sample(s, deterministic=deterministic)
        act = policy.to_env(raw)
        res = env.step(idx, act)
        nxt = res.obs.to(device)
        b["obs"][t, idx], b["next_obs"][t, idx] = s, nxt
        b["raw"][t, idx], b["act"][t, idx] = raw, act
        b["rew"][t, idx] = res.reward.to(device)
        term, trunc = res.terminated.to(device), res.truncated.to(device)
        if t == T - 1:
            trunc = trunc | ~term
        b["terminated"][t, idx], b["truncated"][t, idx] = term, trunc
        b["mask"][t, idx] = True
        if res.ood is not None:
            b["ood"][t, idx] = res.ood.to(device)
        obs[idx] = nxt
        alive[idx[term | trunc]] = False
        steps = t + 1
        if not alive.any():
            break
    b = {k: v[:steps] for k, v in buf.data.items()}
    return EpisodeBatch(obs=b["obs"], raw_actions=b["raw"], actions=b["act"], rewards=b["rew"],
                        next_obs=b["next_obs"], terminated=b["terminated"], truncated=b["truncated"], ood=b["ood"],
                        mask=b["mask"])
