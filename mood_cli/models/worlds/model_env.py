"""A learned world as a batched environment, so the policy algorithms never know which model they run in.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mood_cli.envs.rollouts import StepResult
from mood_cli.models.worlds.base import WorldModel, usable

__all__ = ["ModelEnv"]


class ModelEnv:
    """A learned world as a :class:`~mood_cli.envs.rollouts.BatchEnv`.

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
