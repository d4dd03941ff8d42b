r"""IQL, Implicit Q-Learning (Kostrikov, Nair and Levine, ICLR 2022), model-free and fully offline.

IQL never queries the critic at an action outside the data. A value network :math:`V_\psi` fits an upper
expectile of the (target) critics over the data's actions, the critics :math:`Q_{\theta_1}, Q_{\theta_2}`
regress onto :math:`r + \gamma V(s')`, and the policy is extracted by advantage-weighted regression
(the paper's eqs. (5), (6) and (7))::

    L_V(psi)     = E_D[ L_2^tau( min_i Qbar_i(s, a) - V_psi(s) ) ],   L_2^tau(u) = |tau - 1(u < 0)| u^2
    L_Q(theta)   = sum_i E_D[ (r + gamma (1 - d) V_psi(s') - Q_theta_i(s, a))^2 ]
    L_pi(phi)    = -E_D[ min(exp(beta (min_i Qbar_i(s, a) - V_psi(s))), w_max) log pi_phi(a | s) ]
    Qbar_i      <- (1 - tau_p) Qbar_i + tau_p Q_theta_i        (after every step)

with the expectile :math:`\tau` = 0.7 and the inverse temperature :math:`\beta` = 3 of the paper's MuJoCo
locomotion runs and :math:`w_{max}` = 100. One step updates V, then the critics, then the policy, each with
Adam (3e-4); the policy's learning rate decays along a cosine to 0 over the run's steps. The policy is a
Gaussian with a tanh mean and a free (state-independent) log-std; rewards are multiplied by
1000 / (max - min) of the data's episode returns (the paper's Appendix B), states standardised.
Each call of :meth:`IQL.train` reports the means over its steps of the three losses, of the advantage
``A = min_i Qbar_i - V``, of the weights (mean and maximum) and of the critics at the data's actions.
"""

from __future__ import annotations

import copy
import math

import torch
from torch import Tensor

from mood_cli.agents.configs import IQLConfig
from mood_cli.agents.offline import Batch, Ensemble, OfflineLearner, ReplayData, adam, make_actor, polyak
from mood_cli.data.datasets import TransitionData
from mood_cli.models.layers import mlp

__all__ = ["IQLConfig", "IQL", "expectile_loss", "return_scale"]


def expectile_loss(u: Tensor, expectile: float) -> Tensor:
    """``mean(|tau - 1(u < 0)| u^2)``: the asymmetric squared loss whose minimiser is the tau-expectile."""
    weight = torch.where(u < 0, 1.0 - expectile, expectile)
    return (weight * u**2).mean()


def return_scale(data: TransitionData, scale: float) -> float:
    """``scale / (max - min)`` of the data's episode returns (1 where every episode returned the same)."""
    returns = data.episode_returns()
    spread = float(returns.max() - returns.min()) if len(returns) else 0.0
    return scale / spread if spread > 0 else 1.0


class IQL(OfflineLearner):
    """Trains a tanh-mean Gaussian ``policy`` from a data set; :meth:`train` runs gradient steps, no env needed."""

    name = "iql"
    stat_keys = ("q_loss", "v_loss", "actor_loss", "adv_mean", "weight_mean", "weight_max", "q_mean")
    saved = ("policy", "q", "q_target", "v", "opt_q", "opt_v", "opt_pi")

    def __init__(self, data: TransitionData, action_low: list[float], action_high: list[float], config: IQLConfig,
                 device: torch.device | str = "cpu", total_steps: int = 1_000_000) -> None:
        super().__init__(config, device, total_steps)
        self.policy = make_actor(data, action_low, action_high, config.hidden, log_std=0.0).to(self.device)
        self.data = ReplayData(data, self.policy, self.device, return_scale(data, config.return_scale))
        n, m = data.obs_dim, data.act_dim
        self.q = Ensemble(2, n + m, 1, config.hidden).to(self.device)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.v = mlp(n, 1, config.hidden, "relu").to(self.device)
        self.opt_q = adam(self.q.parameters(), config.lr)
        self.opt_v = adam(self.v.parameters(), config.lr)
        self.opt_pi = adam(self.policy.parameters(), config.lr)

    def actor_lr(self) -> float:
        """The cosine-decayed policy learning rate of the next step (``CosineAnnealingLR`` over the run)."""
        return self.config.lr * 0.5 * (1 + math.cos(math.pi * min(self.steps, self.total_steps) / self.total_steps))

    def update(self, b: Batch, gen: torch.Generator) -> dict[str, Tensor]:
        cfg = self.config
        sa = torch.cat([b.s, b.a], dim=1)
        with torch.no_grad():
            q_bar = self.q_target(sa).min(0).values.squeeze(-1)
            v_next = self.v(b.s2).squeeze(-1)
        # V: the expectile of the target critics' minimum at the data's action
        adv = q_bar - self.v(b.s).squeeze(-1)
        v_loss = expectile_loss(adv, cfg.expectile)
        self.opt_v.zero_grad()
        v_loss.backward()
        self.opt_v.step()
        # Q: TD regression onto r + gamma V(s'), never bootstrapping from an action outside the data
        q = self.q(sa).squeeze(-1)
        target = b.r + cfg.gamma * (1 - b.done) * v_next
        q_loss = ((q - target) ** 2).mean(1).sum()
        self.opt_q.zero_grad()
        q_loss.backward()
        self.opt_q.step()
        polyak(self.q_target, self.q, cfg.tau)
        # policy: advantage-weighted regression onto the data's actions
        adv = adv.detach()
        w = torch.exp(cfg.temperature * adv).clamp(max=cfg.max_weight)
        pi = self.policy
        log_prob = torch.distributions.Normal(pi.mu(b.s), pi.log_std.exp(), validate_args=False).log_prob(b.a).sum(-1)
        actor_loss = -(w * log_prob).mean()
        for group in self.opt_pi.param_groups:
            group["lr"] = self.actor_lr()
        self.opt_pi.zero_grad()
        actor_loss.backward()
        self.opt_pi.step()
        return {"q_loss": q_loss, "v_loss": v_loss, "actor_loss": actor_loss, "adv_mean": adv.mean(),
                "weight_mean": w.mean(), "weight_max": w.max(), "q_mean": q.detach().mean()}
