"""Batched episode rollouts: the one loop every algorithm and every environment shares.

An environment (a batch of real gym envs or a learned world model) implements
:class:`BatchEnv`: ``reset(n, seed)`` starts ``n`` episodes and ``step(idx, a)`` advances
the alive ones (indices ``idx``). :func:`rollout` runs a policy until every episode has
terminated, been truncated, or reached ``max_steps``, and returns padded (T, N) tensors.

:func:`rollout_arrays` is the same loop for an env that steps numpy arrays (:class:`ArrayEnv`, e.g.
:class:`~mood_cli.envs.real.RealEnv`) and an actor that maps numpy observations to actions: at a
batch of a few envs each torch call costs as much as a small env's step, so the loop keeps its
bookkeeping in numpy and builds the same :class:`EpisodeBatch` once at the end.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch import Tensor

__all__ = ["StepResult", "BatchEnv", "ArrayEnv", "EpisodeBatch", "rollout", "rollout_arrays"]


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


class ArrayEnv(Protocol):
    """A batch env that also steps numpy arrays: float32 observations, rewards, and bool flags."""

    max_steps: int

    def reset_arrays(self, n: int, seed: int) -> np.ndarray: ...

    def step_arrays(self, idx: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, ...]: ...


#: ``actor(obs) -> (raw, action)``: the policy's sample and the action the env receives, float32 arrays.
Actor = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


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


_ROW_KEYS = ("obs", "next_obs", "raw", "act", "rew", "terminated", "truncated")


def rollout_arrays(env: ArrayEnv, actor: Actor, n: int, seed: int) -> EpisodeBatch:
    """:func:`rollout` on the CPU with numpy stepping: the same batch, bit for bit, for an actor that
    computes what ``policy.to_env(policy.sample(obs))`` does (``n`` episodes of ``env``)."""
    s = env.reset_arrays(n, seed)
    T = env.max_steps
    steps: list[tuple[np.ndarray, ...]] = []  # per step: the alive episodes' ids, then a row per _ROW_KEYS
    idx = np.arange(n)
    for t in range(T):
        raw, act = actor(s)
        nxt, rew, term, trunc = env.step_arrays(idx, act)
        if t == T - 1:
            trunc = trunc | ~term
        steps.append((idx, s, nxt, raw, act, rew, term, trunc))
        ended = term | trunc
        if ended.any():
            keep = ~ended
            idx, s = idx[keep], nxt[keep]
            if len(idx) == 0:
                break
        else:
            s = nxt
    return _padded_batch(steps, n)


def _padded_batch(steps: list[tuple[np.ndarray, ...]], n: int) -> EpisodeBatch:
    """The (T, N) tensors of :func:`rollout_arrays`'s per-step rows."""
    alive_ids, *columns = zip(*steps, strict=True)
    rows = dict(zip(_ROW_KEYS, columns, strict=True))
    ep = np.concatenate(alive_ids)
    step = np.repeat(np.arange(len(steps)), [len(i) for i in alive_ids])

    def padded(key: str) -> Tensor:
        flat = torch.from_numpy(np.concatenate(rows[key]))
        out = torch.zeros((len(steps), n, *flat.shape[1:]), dtype=flat.dtype)  # torch's allocator, as rollout's
        out.numpy()[step, ep] = flat.numpy()
        return out

    mask = torch.zeros((len(steps), n), dtype=torch.bool)
    mask.numpy()[step, ep] = True
    return EpisodeBatch(obs=padded("obs"), raw_actions=padded("raw"), actions=padded("act"), rewards=padded("rew"),
                        next_obs=padded("next_obs"), terminated=padded("terminated"),
                        truncated=padded("truncated"), ood=torch.zeros((len(steps), n), dtype=torch.bool), mask=mask)
