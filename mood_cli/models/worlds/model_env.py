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

import torch
from torch import Tensor

from mood_cli.envs.rollouts import StepResult
from mood_cli.models.compiled import RowCompiled
from mood_cli.models.worlds.base import WorldModel, usable
from mood_cli.models.worlds.flow import FACTORS

__all__ = ["ModelEnv", "OOD_CUTS", "OOD_SCORES"]

OOD_CUTS = ("terminal", "bootstrap")
OOD_SCORES = ("tuple", "transition")


class ModelEnv:
    """A learned world as a :class:`~mood_cli.envs.rollouts.BatchEnv`.

    Episodes start from states drawn from the data set's episode starts. A step is cut as out of
    distribution when its score is below ``threshold`` or when the model returns a non-finite or
    exploded value (above ``EXPLODED``); such a prediction is replaced by the current state and zero
    reward so it cannot poison the policy gradient. With ``compile=True`` the step's arithmetic
    (:meth:`transition`) runs through ``torch.compile``. ``cut_counts`` counts the cut steps and, of those,
    the ones whose factor (``state``: log p(s); ``action``: log p(a | s); ``transition``:
    log p(s', r | s, a)) fell below its own threshold in ``factor_thresholds``.
    """

    def __init__(self, world: WorldModel, start_states: Tensor, threshold: float = float("-inf"),
                 max_steps: int | None = None, device: torch.device | str = "cpu", cut: str = "terminal",
                 score: str = "tuple", factor_thresholds: dict[str, float] | None = None,
                 compile: bool = False) -> None:
        if cut not in OOD_CUTS or score not in OOD_SCORES:
            raise ValueError(f"cut must be one of {OOD_CUTS} and score one of {OOD_SCORES}")
        self.world = world.to(device).eval()
        self.device = torch.device(device)
        self.starts = start_states.float().to(device)
        self.threshold = float(threshold)
        self.cut, self.score = cut, score
        self.factor_thresholds = (torch.tensor([factor_thresholds[f] for f in FACTORS], device=device)
                                  if factor_thresholds else None)
        self._counts = torch.zeros(1 + len(FACTORS), dtype=torch.long, device=device)
        self.obs_dim, self.act_dim = world.obs_dim, world.act_dim
        self.action_low = torch.tensor(world.facts["action_low"], device=device)
        self.action_high = torch.tensor(world.facts["action_high"], device=device)
        self.max_steps = int(max_steps or world.facts["max_steps"])
        self.state = torch.zeros(0, self.obs_dim, device=device)
        #: the step's arithmetic, compiled per padded batch size with ``compile=True`` (:mod:`mood_cli.models.compiled`)
        self._transition = RowCompiled(self.transition) if compile else self.transition

    def reset(self, n: int, seed: int) -> Tensor:
        gen = torch.Generator().manual_seed(seed)
        pick = torch.randint(len(self.starts), (n,), generator=gen).to(self.device)
        self.world.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.state = self.starts[pick].clone()
        return self.state.clone()

    @property
    def cut_counts(self) -> dict[str, int]:
        """Cut steps since the last :meth:`reset_counts`, and how many of them each factor fell below."""
        return dict(zip(("cuts", *FACTORS), self._counts.tolist(), strict=True))

    def reset_counts(self) -> None:
        self._counts.zero_()

    @torch.no_grad()
    def step(self, idx: Tensor, actions: Tensor) -> StepResult:
        s = self.state[idx]
        nxt, r, done, ood, logp, low = self._transition(s, actions.to(self.device))
        self._counts[0] += ood.sum()  # counted on the device: no host sync per step
        if low is not None:
            self._counts[1:] += low.sum(0)
        self.state[idx] = nxt
        if self.cut == "terminal":
            return StepResult(obs=nxt, reward=r, terminated=done | ood, truncated=torch.zeros_like(ood),
                              ood=ood, log_p=logp)
        return StepResult(obs=nxt, reward=r, terminated=done, truncated=ood, ood=ood, log_p=logp)

    def transition(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor | None]:
        """One model step without side effects: ``(s', r, done, ood, log_p, low)``.

        ``done`` is the termination rule's verdict, ``ood`` the cut; with ``cut="terminal"`` a cut step's
        ``s'`` is ``s`` and its reward 0 (eq. (8)), with ``cut="bootstrap"`` only an unusable prediction is
        replaced. ``low`` (B, 3) marks, on cut steps, the factors below their own thresholds (None without them).
        """
        nxt, r, logp, factors = self.world.predict_factors(s, a)
        score = logp if self.score == "tuple" else factors[:, 2]
        bad = ~usable(nxt, r) | torch.isnan(score)
        done = self.world.terminated(nxt) & ~bad  # the env's rule or the learned one; a termination is not a cut
        ood = (bad | (score < self.threshold)) & ~done
        low = None
        if factors is not None and self.factor_thresholds is not None:
            low = (factors < self.factor_thresholds) & ood[:, None]
        replace = ood if self.cut == "terminal" else bad
        nxt = torch.where(replace[:, None], s, nxt)
        r = torch.where(replace, torch.zeros_like(r), r)
        return nxt, r, done, ood, logp, low
