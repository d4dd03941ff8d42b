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


@torch.no_grad()
def rollout(env: BatchEnv, policy: Policy, n: int, seed: int, deterministic: bool = False,
            device: torch.device | str = "cpu") -> EpisodeBatch:
    """Run ``n`` episodes of ``policy`` in ``env`` side by side until all have ended.

    Each step only appends the alive episodes' rows to per-key lists; the padded (T, N)
    tensors are scattered once at the end, so a step costs no buffer writes and short
    episodes cost no long buffers.
    """
    s = env.reset(n, seed).to(device)
    T = env.max_steps
    rows: dict[str, list[Tensor]] = {k: [] for k in
                                     ("obs", "next_obs", "raw", "act", "rew", "terminated", "truncated", "ood")}
    alive_ids: list[Tensor] = []
    idx = torch.arange(n, device=device)  # the alive episodes, ascending; s holds their states in that order
    for t in range(T):
        raw = policy.sample(s, deterministic=deterministic)
        act = policy.to_env(raw)
        res = env.step(idx, act)
        nxt = res.obs.to(device)
        term, trunc = res.terminated.to(device), res.truncated.to(device)
        if t == T - 1:
            trunc = trunc | ~term
        ood = res.ood.to(device) if res.ood is not None else torch.zeros_like(term)
        for k, v in (("obs", s), ("next_obs", nxt), ("raw", raw), ("act", act), ("rew", res.reward.to(device)),
                     ("terminated", term), ("truncated", trunc), ("ood", ood)):
            rows[k].append(v)
        alive_ids.append(idx)
        ended = term | trunc
        if ended.any():  # only then do the alive set and its states shrink
            keep = ~ended
            idx, s = idx[keep], nxt[keep]
            if len(idx) == 0:
                break
        else:
            s = nxt
    steps = len(alive_ids)
    ep = torch.cat(alive_ids)
    step = torch.repeat_interleave(torch.arange(steps, device=device),
                                   torch.tensor([len(i) for i in alive_ids], device=device))

    def padded(key: str) -> Tensor:
        flat = torch.cat(rows[key])
        out = torch.zeros((steps, n, *flat.shape[1:]), dtype=flat.dtype, device=device)
        out[step, ep] = flat
        return out

    mask = torch.zeros((steps, n), dtype=torch.bool, device=device)
    mask[step, ep] = True
    return EpisodeBatch(obs=padded("obs"), raw_actions=padded("raw"), actions=padded("act"), rewards=padded("rew"),
                        next_obs=padded("next_obs"), terminated=padded("terminated"),
                        truncated=padded("truncated"), ood=padded("ood"), mask=mask)
