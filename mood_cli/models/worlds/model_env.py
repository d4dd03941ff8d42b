r"""A learned world as a batched environment, so the policy algorithms never know which model they run in.

The OOD cut of the paper's Sec. III-C (eq. (8)): a step whose score is below the threshold ``c``
ends the episode. ``cut="terminal"`` (the paper) makes it a termination with no reward for the
rejected step and nothing to bootstrap from; ``cut="bootstrap"`` keeps the step's reward and
next state and marks the episode truncated, so PPO bootstraps from the rejected state. The score
is the tuple's :math:`\log p(s, a, s', r)` (``score="tuple"``, the paper) or the transition's
:math:`\log p(s', r \mid s, a)` (``score="transition"``). A step that the termination rule ends (the env's,
or the one learned from the data: :meth:`~mood_cli.models.worlds.base.WorldModel.terminated`) is a
termination, never a cut.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor

from mood_cli.envs.rollouts import StepResult
from mood_cli.models.steps import choose_step, world_predictor
from mood_cli.models.worlds.base import WorldModel
from mood_cli.models.worlds.flow import FACTORS

__all__ = ["ModelEnv", "OOD_CUTS", "OOD_SCORES", "step_together"]

OOD_CUTS = ("terminal", "bootstrap")
OOD_SCORES = ("tuple", "transition")


class ModelEnv:
    """A learned world as a :class:`~mood_cli.envs.rollouts.BatchEnv`.

    Episodes start from states drawn from the data set's episode starts. A step is cut as out of
    distribution when its score is below ``threshold`` or when the model returns a non-finite or
    exploded value (above ``EXPLODED``); such a prediction is replaced by the current state and zero
    reward so it cannot poison the policy gradient. ``step`` says how the world's prediction (:attr:`predict`)
    runs (:mod:`mood_cli.models.steps`: ``auto``, the default, the fastest correct one; ``eager``, ``fused``,
    ``compiled``); :attr:`step_choice` holds the kind that runs and why. ``cut_counts`` counts the
    cut steps and, of those, the ones whose prediction was unusable (outside the support box, non-finite or
    exploded) and the ones whose factor (``state``: log p(s); ``action``: log p(a | s); ``transition``:
    log p(s', r | s, a)) fell below its own threshold in ``factor_thresholds``.
    """

    def __init__(self, world: WorldModel, start_states: Tensor, threshold: float = float("-inf"),
                 max_steps: int | None = None, device: torch.device | str = "cpu", cut: str = "terminal",
                 score: str = "tuple", factor_thresholds: dict[str, float] | None = None,
                 step: str = "auto") -> None:
        if cut not in OOD_CUTS or score not in OOD_SCORES:
            raise ValueError(f"cut must be one of {OOD_CUTS} and score one of {OOD_SCORES}")
        self.world = world.to(device).eval()
        self.device = torch.device(device)
        self.starts = start_states.float().to(device)
        self.threshold = float(threshold)
        self.cut, self.score = cut, score
        self.factor_thresholds = (torch.tensor([factor_thresholds[f] for f in FACTORS], device=device)
                                  if factor_thresholds else None)
        self._counts = torch.zeros(2 + len(FACTORS), dtype=torch.long, device=device)
        self.obs_dim, self.act_dim = world.obs_dim, world.act_dim
        self.action_low = torch.tensor(world.facts["action_low"], device=device)
        self.action_high = torch.tensor(world.facts["action_high"], device=device)
        self.max_steps = int(max_steps or world.facts["max_steps"])
        self.state = torch.zeros(0, self.obs_dim, device=device)
        self.generator = torch.Generator(device=self.device)
        #: the step kind that runs, and why (:func:`~mood_cli.models.steps.choose_step`)
        self.step_choice = choose_step(self.world, step, self.device)
        #: ``(s, a, *drawn) -> (s', r, log_p, factors, usable, terminated)``, each row its own (so rows of
        #: several envs can share one call), without side effects
        self.predict = world_predictor(self.world, self.step_choice)

    @property
    def cut_counts(self) -> dict[str, int]:
        """Cut steps since the last :meth:`reset_counts`, how many of them were cut because the prediction was
        unusable (``unusable``: outside the world's support box, non-finite or exploded, whatever its score),
        and how many of them each factor fell below."""
        return dict(zip(("cuts", "unusable", *FACTORS), self._counts.tolist(), strict=True))

    def reset_counts(self) -> None:
        self._counts.zero_()

    def reset(self, n: int, seed: int) -> Tensor:
        gen = torch.Generator().manual_seed(seed)
        pick = torch.randint(len(self.starts), (n,), generator=gen).to(self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)  # a sampling world's draws
        self.state = self.starts[pick].clone()
        return self.state.clone()

    @torch.no_grad()
    def step(self, idx: Tensor, actions: Tensor) -> StepResult:
        return step_together([self], [idx], [actions])[0]

    def _finish(self, idx: Tensor, s: Tensor, nxt: Tensor, r: Tensor, logp: Tensor, factors: Tensor | None,
                ok: Tensor, term: Tensor) -> StepResult:
        """The cut, the termination and the new states of the episodes ``idx`` from the world's prediction
        (``ok``: :func:`usable`; ``term``: the world's termination rule on ``nxt``)."""
        score = logp if self.score == "tuple" else factors[:, 2]
        bad = ~ok | torch.isnan(score)
        done = term & ~bad  # the env's rule or the learned one; a termination is not a cut
        ood = (bad | (score < self.threshold)) & ~done
        self._counts[:2] += torch.stack((ood, bad)).sum(1)  # counted on the device: no host sync per step
        if factors is not None and self.factor_thresholds is not None:
            self._counts[2:] += ((factors < self.factor_thresholds) & ood[:, None]).sum(0)
        if self.cut == "terminal":  # eq. (8): the rejected step earns nothing and the episode ends there
            keep = ~ood
            nxt = torch.where(keep[:, None], nxt, s)
            r = torch.where(keep, r, torch.zeros_like(r))
            self.state[idx] = nxt
            return StepResult(obs=nxt, reward=r, terminated=done | ood, truncated=torch.zeros_like(ood),
                              ood=ood, log_p=logp)
        nxt = torch.where(bad[:, None], s, nxt)
        r = torch.where(bad, torch.zeros_like(r), r)
        self.state[idx] = nxt
        return StepResult(obs=nxt, reward=r, terminated=done, truncated=ood, ood=ood, log_p=logp)


@torch.no_grad()
def step_together(envs: Sequence[ModelEnv], idxs: Sequence[Tensor], actions: Sequence[Tensor]) -> list[StepResult]:
    """One step of several ModelEnvs of one world (several seeds' episode batches) in one world call.

    The alive rows of every env are concatenated, the world predicts them in one batched call, and the
    prediction is split back, each env applying its own cut, termination and counts. A sampling world
    (MOPO) takes each env's random numbers from that env's own generator (:meth:`WorldModel.draw`), the
    numbers the env would draw stepping alone; so a row's prediction differs from the env's own step
    only by the floating-point rounding of a batched matrix product of another size
    (``docs/design.md``, "Several seeds in one process").
    """
    world = envs[0].world
    if any(env.world is not world for env in envs):
        raise ValueError("step_together steps envs that share one world model")
    states = [env.state[idx] for env, idx in zip(envs, idxs, strict=True)]
    acts = [a.to(env.device) for env, a in zip(envs, actions, strict=True)]
    drawn = [world.draw(len(s), env.generator) for env, s in zip(envs, states, strict=True)]
    if len(envs) == 1:
        s, a, d = states[0], acts[0], drawn[0]
    else:
        s, a, d = torch.cat(states), torch.cat(acts), tuple(torch.cat(x) for x in zip(*drawn, strict=True))
    pred = envs[0].predict(s, a, *d)  # row by row: the same for any batch
    if len(envs) == 1:
        preds = [pred]
    else:
        sizes = [len(s) for s in states]
        preds = list(zip(*(x.split(sizes) if x is not None else [None] * len(sizes) for x in pred), strict=True))
    return [env._finish(idx, s, *p) for env, idx, s, p in zip(envs, idxs, states, preds, strict=True)]
