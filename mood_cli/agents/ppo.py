r"""PPO (Schulman et al. 2017) on batches of whole episodes, readable top to bottom.

Per update: roll out ``batch_episodes`` episodes, compute GAE(gamma, lambda) advantages
with :math:`\delta_t = r_t + \gamma (1 - \text{term}_t) V(s_{t+1}) - V(s_t)`, so a
truncated episode (time limit or the model's OOD truncation) bootstraps from the value of
its last state while a terminated one does not. With ``ood_bootstrap=False`` an OOD
truncation counts as a termination instead (no value after a prediction the flow rejects,
as REINFORCE's Monte-Carlo return has none). Then ``epochs`` passes of minibatch SGD on

.. math:: L = -\min(\rho A, \text{clip}(\rho, 1 - \epsilon, 1 + \epsilon) A) + (V - \hat R)^2

with the advantages standardised per minibatch, separate Adam optimisers for the policy
and the critic (the paper: 1e-4 and 3e-3), and the global gradient norm clipped to 0.5.
The critic reads the policy's observation normaliser, which is saved with the policy.

Each update reports what CleanRL's PPO logs, averaged over its minibatches: the policy and value
losses, the policy's entropy, the approximate KL :math:`E[(\rho - 1) - \log \rho]`, the fraction of
ratios outside the clip range, and the explained variance :math:`1 - Var[\hat R - V] / Var[\hat R]`
of the critic's values before the update.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from mood_cli.agents.configs import PPOConfig
from mood_cli.agents.policy import GaussianPolicy
from mood_cli.envs.rollouts import EpisodeBatch
from mood_cli.models.layers import mlp

__all__ = ["PPOConfig", "PPO", "gae", "explained_variance"]


def explained_variance(predicted: Tensor, target: Tensor) -> float:
    r""":math:`1 - Var[y - \hat y] / Var[y]` (NaN when the targets do not vary), as CleanRL logs it."""
    var = target.var(unbiased=False).item()
    return float("nan") if var == 0 else 1 - (target - predicted).var(unbiased=False).item() / var


def gae(rewards: Tensor, values: Tensor, next_values: Tensor, terminated: Tensor, mask: Tensor,
        gamma: float, lam: float) -> Tensor:
    """Generalised advantage estimates for padded (T, N) episodes."""
    adv = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        delta = rewards[t] + gamma * (~terminated[t]) * next_values[t] - values[t]
        # the next step of the same episode exists only where mask[t + 1]
        cont = mask[t + 1] if t + 1 < rewards.shape[0] else torch.zeros_like(mask[t])
        running = (delta + gamma * lam * cont * running) * mask[t]
        adv[t] = running
    return adv


class PPO:
    """Clipped-surrogate PPO with a separate (64, 64) critic."""

    name = "ppo"
    stat_keys = ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "explained_variance")

    def __init__(self, policy: GaussianPolicy, config: PPOConfig) -> None:
        self.policy, self.config = policy, config
        self.critic = mlp(policy.config["obs_dim"], 1, config.hidden, "tanh", out_gain=1.0)
        self.opt = torch.optim.Adam(policy.parameters(), lr=config.lr, eps=1e-5)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=config.critic_lr, eps=1e-5)

    def value(self, obs: Tensor) -> Tensor:
        return self.critic(self.policy.norm(obs)).squeeze(-1)

    def update(self, batch: EpisodeBatch) -> dict[str, float]:
        cfg = self.config
        self.critic.to(batch.obs.device)
        self.policy.norm.update(batch.episode_major(batch.obs))
        with torch.no_grad():
            values, next_values = self.value(batch.obs), self.value(batch.next_obs)
            ends = batch.terminated if cfg.ood_bootstrap else batch.terminated | batch.ood
            adv = gae(batch.rewards, values, next_values, ends, batch.mask, cfg.gamma, cfg.gae_lambda)
            returns = adv + values
            obs, raw = batch.obs[batch.mask], batch.raw_actions[batch.mask]
            old_logp = self.policy.log_prob(obs, raw)
            adv, returns = adv[batch.mask], returns[batch.mask]
        n = obs.shape[0]
        stats = dict.fromkeys(self.stat_keys[:-1], 0.0)
        steps = 0
        for _ in range(cfg.epochs):
            for idx in torch.randperm(n, device=obs.device).split(cfg.minibatch_size):
                a = adv[idx]
                a = (a - a.mean()) / (a.std(unbiased=False) + 1e-8) if len(idx) > 1 else a * 0
                log_ratio = self.policy.log_prob(obs[idx], raw[idx]) - old_logp[idx]
                ratio = torch.exp(log_ratio)
                entropy = self.entropy()  # before the step, as CleanRL measures it
                policy_loss = -torch.min(ratio * a, ratio.clamp(1 - cfg.clip, 1 + cfg.clip) * a).mean()
                value_loss = 0.5 * ((self.value(obs[idx]) - returns[idx]) ** 2).mean()
                self.opt.zero_grad()
                self.critic_opt.zero_grad()
                (policy_loss + value_loss).backward()
                torch.nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
                torch.nn.utils.clip_grad_norm_(self.critic.parameters(), cfg.max_grad_norm)
                self.opt.step()
                self.critic_opt.step()
                with torch.no_grad():
                    stats["policy_loss"] += policy_loss.item()
                    stats["value_loss"] += value_loss.item()
                    stats["entropy"] += entropy
                    stats["approx_kl"] += ((ratio - 1) - log_ratio).mean().item()
                    stats["clip_fraction"] += ((ratio - 1).abs() > cfg.clip).float().mean().item()
                steps += 1
        out = {k: v / max(steps, 1) for k, v in stats.items()}
        return {**out, "explained_variance": explained_variance(values[batch.mask], returns)}

    def entropy(self) -> float:
        """The policy's entropy, the same in every state: sum_i (1 + log 2 pi) / 2 + log sigma_i."""
        return float((0.5 * (1 + math.log(2 * math.pi)) + self.policy.log_std.detach()).sum())

    def state_dict(self) -> dict:
        return {"policy": self.policy.state_dict(), "critic": self.critic.state_dict(),
                "opt": self.opt.state_dict(), "critic_opt": self.critic_opt.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.policy.load_state_dict(state["policy"])
        self.critic.load_state_dict(state["critic"])
        self.opt.load_state_dict(state["opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
