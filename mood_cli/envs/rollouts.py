"""Batched episode rollouts: the one loop every algorithm and every environment shares.

An environment (a batch of real gym envs or a learned world model) implements
:class:`BatchEnv`: ``reset(n, seed)`` starts ``n`` episodes and ``step(idx, a)`` advances
the alive ones (indices ``idx``). :func:`rollout` runs a policy until every episode has
terminated, been truncated, or reached ``max_steps``, and returns padded (T, N) tensors;
:func:`rollout_together` runs several (env, policy) rollouts in lockstep, stepping their envs in one call.

:func:`rollout_arrays` is the same loop for an env that steps numpy arrays (:class:`ArrayEnv`, e.g.
:class:`~mood_cli.envs.real.RealEnv`) and an actor that maps numpy observations to actions: at a
batch of a few envs each torch call costs as much as a small env's step, so the loop keeps its
bookkeeping in numpy and builds the same :class:`EpisodeBatch` once at the end.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch
from torch import Tensor

__all__ = ["StepResult", "BatchEnv", "ArrayEnv", "EpisodeBatch", "Policy", "JointStep", "rollout", "rollout_together",
           "step_each", "rollout_arrays"]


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


class _Episodes:
    """One batch of episodes in progress: the alive episodes' states and the rows recorded so far.

    Each step only appends the alive episodes' rows to per-key lists; the padded (T, N)
    tensors are scattered once at the end (:meth:`batch`), so a step costs no buffer writes and
    short episodes cost no long buffers.
    """

    KEYS = ("obs", "next_obs", "raw", "act", "rew", "terminated", "truncated", "ood")

    def __init__(self, env: BatchEnv, policy: Policy, n: int, seed: int, deterministic: bool,
                 device: torch.device | str) -> None:
        self.env, self.policy, self.n, self.deterministic, self.device = env, policy, n, deterministic, device
        self.s = env.reset(n, seed).to(device)
        self.rows: dict[str, list[Tensor]] = {k: [] for k in self.KEYS}
        self.alive_ids: list[Tensor] = []
        self.idx = torch.arange(n, device=device)  # the alive episodes, ascending; s holds their states in that order
        self.done = env.max_steps < 1

    def act(self) -> tuple[Tensor, Tensor]:
        """The policy's actions for the alive episodes: ``(idx, env-scale actions)`` to step with."""
        self.raw = self.policy.sample(self.s, deterministic=self.deterministic)
        self.act_env = self.policy.to_env(self.raw)
        return self.idx, self.act_env

    def record(self, res: StepResult) -> None:
        """Append the step's rows and drop the episodes it ended."""
        device, t = self.device, len(self.alive_ids)
        nxt = res.obs.to(device)
        term, trunc = res.terminated.to(device), res.truncated.to(device)
        if t == self.env.max_steps - 1:
            trunc = trunc | ~term
        ood = res.ood.to(device) if res.ood is not None else torch.zeros_like(term)
        for k, v in (("obs", self.s), ("next_obs", nxt), ("raw", self.raw), ("act", self.act_env),
                     ("rew", res.reward.to(device)), ("terminated", term), ("truncated", trunc), ("ood", ood)):
            self.rows[k].append(v)
        self.alive_ids.append(self.idx)
        ended = term | trunc
        if ended.any():  # only then do the alive set and its states shrink
            keep = ~ended
            self.idx, self.s = self.idx[keep], nxt[keep]
        else:
            self.s = nxt
        self.done = len(self.idx) == 0 or t + 1 >= self.env.max_steps

    def batch(self) -> EpisodeBatch:
        device, n = self.device, self.n
        steps = len(self.alive_ids)
        ep = torch.cat(self.alive_ids)
        step = torch.repeat_interleave(torch.arange(steps, device=device),
                                       torch.tensor([len(i) for i in self.alive_ids], device=device))

        def padded(key: str) -> Tensor:
            flat = torch.cat(self.rows[key])
            out = torch.zeros((steps, n, *flat.shape[1:]), dtype=flat.dtype, device=device)
            out[step, ep] = flat
            return out

        mask = torch.zeros((steps, n), dtype=torch.bool, device=device)
        mask[step, ep] = True
        return EpisodeBatch(obs=padded("obs"), raw_actions=padded("raw"), actions=padded("act"),
                            rewards=padded("rew"), next_obs=padded("next_obs"), terminated=padded("terminated"),
                            truncated=padded("truncated"), ood=padded("ood"), mask=mask)


#: Steps several envs at once: ``step(envs, idxs, actions)`` -> one StepResult per env.
JointStep = Callable[[Sequence[BatchEnv], Sequence[Tensor], Sequence[Tensor]], list[StepResult]]


def step_each(envs: Sequence[BatchEnv], idxs: Sequence[Tensor], actions: Sequence[Tensor]) -> list[StepResult]:
    """The plain :data:`JointStep`: each env steps its own alive episodes."""
    return [env.step(idx, a) for env, idx, a in zip(envs, idxs, actions, strict=True)]


@torch.no_grad()
def rollout(env: BatchEnv, policy: Policy, n: int, seed: int, deterministic: bool = False,
            device: torch.device | str = "cpu") -> EpisodeBatch:
    """Run ``n`` episodes of ``policy`` in ``env`` side by side until all have ended."""
    return rollout_together([env], [policy], [n], [seed], deterministic=deterministic, device=device)[0]


@torch.no_grad()
def rollout_together(envs: Sequence[BatchEnv], policies: Sequence[Policy], ns: Sequence[int],
                     seeds: Sequence[int], step: JointStep = step_each, deterministic: bool = False,
                     device: torch.device | str = "cpu") -> list[EpisodeBatch]:
    """Several rollouts at once, one per (env, policy, n, seed): each step, every unfinished rollout's
    policy acts on its own alive episodes and ``step`` advances them all in one call (one batched
    world-model step for envs that share a world: :func:`mood_cli.models.worlds.model_env.step_together`).
    Each batch is the one :func:`rollout` of that env, policy, n and seed records."""
    parts = [_Episodes(e, p, n, s, deterministic, device) for e, p, n, s in zip(envs, policies, ns, seeds, strict=True)]
    while live := [p for p in parts if not p.done]:
        moves = [p.act() for p in live]
        results = step([p.env for p in live], [m[0] for m in moves], [m[1] for m in moves])
        for part, res in zip(live, results, strict=True):
            part.record(res)
    return [p.batch() for p in parts]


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
