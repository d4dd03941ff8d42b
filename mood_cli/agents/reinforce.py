"""REINFORCE (Williams 1992), readable top to bottom.

Episodes are rolled out in parallel, ``batch_episodes`` at a time. The discounted
return-to-go ``G_t = sum_k gamma^k r_{t+k}`` is standardised over all steps of the
batch (the baseline: an episode that lasted longer than its batch-mates gets positive
advantages), and the policy takes one Adam step on
``-mean_t log pi(a_t | s_t) A_t`` per ``episodes_per_update`` episodes. With the
default of 1 it keeps the classic one-update-per-episode schedule that the paper's
learning rate (1e-4) belongs to. Each update reports its mean loss and the baseline: the
mean and standard deviation of ``G_t`` it standardised with.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mood_cli.agents.configs import ReinforceConfig
from mood_cli.agents.policy import GaussianPolicy
from mood_cli.envs.rollouts import EpisodeBatch

__all__ = ["ReinforceConfig", "Reinforce", "discounted_returns"]


def discounted_returns(rewards: Tensor, mask: Tensor, gamma: float) -> Tensor:
    """Return-to-go for padded (T, N) rewards; zero where ``mask`` is False."""
    out = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] * mask[t] + gamma * running * mask[t]
        out[t] = running
    return out


class Reinforce:
    """Monte-Carlo policy gradient with a standardised-return baseline."""

    name = "reinforce"
    stat_keys = ("loss", "return_mean", "return_std")

    def __init__(self, policy: GaussianPolicy, config: ReinforceConfig) -> None:
        self.policy, self.config = policy, config
        self.opt = torch.optim.Adam(policy.parameters(), lr=config.lr)

    def update(self, batch: EpisodeBatch) -> dict[str, float]:
        cfg = self.config
        self.policy.norm.update(batch.episode_major(batch.obs))
        g = discounted_returns(batch.rewards, batch.mask, cfg.gamma)
        valid = g[batch.mask]
        mean, std = valid.mean(), valid.std(unbiased=False)
        adv_all = (g - mean) / (std + 1e-8)
        losses = []
        for start in range(0, batch.n, cfg.episodes_per_update):
            cols = slice(start, start + cfg.episodes_per_update)
            mask = batch.mask[:, cols]
            adv = adv_all[:, cols][mask]
            logp = self.policy.log_prob(batch.obs[:, cols][mask], batch.raw_actions[:, cols][mask])
            loss = -(logp * adv.detach()).mean()
            self.opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
            self.opt.step()
            losses.append(loss.item())
        return {"loss": sum(losses) / len(losses), "return_mean": mean.item(), "return_std": std.item()}

    def state_dict(self) -> dict:
        return {"policy": self.policy.state_dict(), "opt": self.opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.opt.load_state_dict(state["opt"])
