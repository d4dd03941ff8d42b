r"""TD3+BC (Fujimoto and Gu, "A Minimalist Approach to Offline Reinforcement Learning", NeurIPS 2021).

TD3 (Fujimoto et al. 2018) with a behaviour-cloning term in the actor's loss and standardised states, nothing
else. The twin critics regress onto a clipped double-Q target at a smoothed target action, and every
``policy_delay``-th step the deterministic actor :math:`\pi_\phi` and the target networks move (the paper's
eqs. (3) and (4))::

    a'          = clip(pi_phibar(s') + clip(eps, -c, c), -1, 1),   eps ~ N(0, sigma^2)
    L_Q(theta)  = sum_i E_D[ (r + gamma (1 - d) min_j Qbar_j(s', a') - Q_theta_i(s, a))^2 ]
    L_pi(phi)   = E_D[ -lambda Q_theta_1(s, pi_phi(s)) + (pi_phi(s) - a)^2 ],
    lambda      = alpha / E_D[ |Q_theta_1(s, pi_phi(s))| ]     (no gradient through lambda)

with alpha 2.5, sigma 0.2, c 0.5 (times the action scale, 1 in the policy's normalised action space),
policy delay 2, Polyak rate 0.005, Adam 3e-4 and batch 256. States are standardised with the data's mean and
standard deviation (+1e-3). The actor is a :class:`~mood_cli.agents.policy.GaussianPolicy` whose tanh mean is
the action; its log-std is never trained (``mood evaluate --stochastic`` would add that fixed noise).
Each call of :meth:`TD3BC.train` reports the mean critic loss and critic value at the data's actions over its
steps, and the actor loss, lambda and the behaviour-cloning term ``mean (pi(s) - a)^2`` over its actor steps.
"""

from __future__ import annotations

import copy

import torch
from torch import Tensor

from mood_cli.agents.configs import TD3BCConfig
from mood_cli.agents.offline import Batch, Ensemble, OfflineLearner, ReplayData, adam, make_actor, polyak
from mood_cli.data.datasets import TransitionData

__all__ = ["TD3BCConfig", "TD3BC", "bc_actor_loss"]


def bc_actor_loss(q: Tensor, pi: Tensor, a: Tensor, alpha: float) -> tuple[Tensor, Tensor, Tensor]:
    """TD3+BC's actor loss ``-lambda mean Q + mean (pi - a)^2`` with ``lambda = alpha / mean |Q|`` (detached);
    returns the loss, lambda and the behaviour-cloning term."""
    lam = alpha / q.abs().mean().detach()
    bc = ((pi - a) ** 2).mean()
    return -lam * q.mean() + bc, lam, bc


class TD3BC(OfflineLearner):
    """Trains a deterministic tanh ``policy`` from a data set; :meth:`train` runs gradient steps, no env needed."""

    name = "td3bc"
    stat_keys = ("critic_loss", "actor_loss", "q_mean", "lambda", "bc_mse")
    saved = ("policy", "actor_target", "q", "q_target", "opt_q", "opt_pi")

    def __init__(self, data: TransitionData, action_low: list[float], action_high: list[float],
                 config: TD3BCConfig, device: torch.device | str = "cpu", total_steps: int = 1_000_000) -> None:
        super().__init__(config, device, total_steps)
        self.policy = make_actor(data, action_low, action_high, config.hidden).to(self.device)
        self.data = ReplayData(data, self.policy, self.device)
        self.actor_target = copy.deepcopy(self.policy.mu).requires_grad_(False)
        self.q = Ensemble(2, data.obs_dim + data.act_dim, 1, config.hidden).to(self.device)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.opt_q = adam(self.q.parameters(), config.lr)
        self.opt_pi = adam(self.policy.mu.parameters(), config.lr)

    def update(self, b: Batch, gen: torch.Generator) -> dict[str, Tensor]:
        cfg = self.config
        with torch.no_grad():  # clipped double-Q target at a smoothed target action
            noise = (self.normal(tuple(b.a.shape), gen) * cfg.policy_noise).clamp(-cfg.noise_clip, cfg.noise_clip)
            a2 = (self.actor_target(b.s2) + noise).clamp(-1.0, 1.0)
            q_next = self.q_target(torch.cat([b.s2, a2], dim=1)).min(0).values.squeeze(-1)
            target = b.r + cfg.gamma * (1 - b.done) * q_next
        q = self.q(torch.cat([b.s, b.a], dim=1)).squeeze(-1)
        critic_loss = ((q - target) ** 2).mean(1).sum()
        self.opt_q.zero_grad()
        critic_loss.backward()
        self.opt_q.step()
        stats = {"critic_loss": critic_loss, "q_mean": q.detach().mean()}
        if (self.steps + 1) % cfg.policy_delay == 0:
            pi = self.policy.mu(b.s)
            q_pi = self.q(torch.cat([b.s, pi], dim=1), members=1).squeeze(-1)
            actor_loss, lam, bc = bc_actor_loss(q_pi, pi, b.a, cfg.td3_alpha)
            params = list(self.policy.mu.parameters())  # the actor's gradient alone: none for the critics
            for p, g in zip(params, torch.autograd.grad(actor_loss, params), strict=True):
                p.grad = g
            self.opt_pi.step()
            polyak(self.q_target, self.q, cfg.tau)
            polyak(self.actor_target, self.policy.mu, cfg.tau)
            stats.update({"actor_loss": actor_loss, "lambda": lam, "bc_mse": bc})
        return stats
