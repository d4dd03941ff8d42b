r"""CQL, Conservative Q-Learning (Kumar, Zhou, Tucker and Levine, NeurIPS 2020), CQL(H) on SAC.

SAC (Haarnoja et al. 2018) with a tanh-Gaussian policy and twin critics, each critic's loss adding a term
that pushes Q down at actions spread over the action space and up at the data's action (the paper's eq. (4)
with the entropy regulariser, CQL(H), and a fixed weight alpha_cql)::

    L_Q(theta_i) = E_D[ (Q_i(s, a) - y)^2 ] + alpha_cql E_D[ T logsumexp_k(Q_i(s, a_k) / T - log q(a_k)) - Q_i(s, a) ]
    y            = r + gamma (1 - d) min_j Qbar_j(s', a'),   a' ~ pi(. | s')
    L_pi(phi)    = E_D[ alpha log pi(a~ | s) - min_i Q_i(s, a~) ],   a~ ~ pi(. | s)
    L(alpha)     = -E_D[ log alpha (log pi(a~ | s) + H_target) ],   H_target = -dim(A)

The logsumexp runs over 3N actions per state (N = 10, importance-weighted, as the authors' code estimates it):
N uniform in [-1, 1]^m with density q = 2^-m, N from pi(. | s) and N from pi(. | s'), each policy action
weighted by its own density q = pi(a_k | .). The weight alpha_cql is 5 (the paper's MuJoCo runs), the
temperature T 1; SAC's entropy weight alpha is tuned automatically to the target entropy -dim(A); the
target has no entropy bonus (as the reference implementations' default for offline data). Policy and
entropy weight learn at 1e-4, the critics at 3e-4 (Adam), Polyak rate 0.005, batch 256.
The policy is a :class:`~mood_cli.agents.policy.GaussianPolicy` whose mean network ends in tanh; the
log-std of the sampled actions comes from a linear head on its last hidden layer (held by the agent, clamped
to [-20, 2]), so a saved checkpoint acts with ``tanh(mean)``, SAC's deterministic action.
Each call of :meth:`CQL.train` reports the means over its steps of both critics' losses, of the conservative
term ``alpha_cql E[logsumexp - Q(s, a)]``, of the logsumexp, of Q at the data's actions, of alpha, of the
policy's entropy estimate ``-log pi`` and of the actor loss.
"""

from __future__ import annotations

import copy
import math

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from mood_cli.agents.configs import CQLConfig
from mood_cli.agents.offline import Batch, Ensemble, OfflineLearner, ReplayData, adam, make_actor, polyak
from mood_cli.data.datasets import TransitionData

__all__ = ["CQLConfig", "CQL", "conservative_gap", "tanh_gaussian_log_prob"]

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0


def tanh_gaussian_log_prob(eps: Tensor, log_std: Tensor, u: Tensor) -> Tensor:
    """``log pi(tanh(u))`` of ``u = mean + exp(log_std) eps``: the Gaussian's log density of ``u`` minus
    ``log |d tanh(u) / du| = 2 (log 2 - u - softplus(-2 u))``, summed over the action's dimensions."""
    gauss = -0.5 * eps**2 - log_std - 0.5 * math.log(2 * math.pi)
    return (gauss - 2 * (math.log(2.0) - u - F.softplus(-2 * u))).sum(-1)


def conservative_gap(q_sampled: Tensor, log_density: Tensor, q_data: Tensor, temperature: float = 1.0) -> Tensor:
    """``T logsumexp_k((Q(s, a_k) - log q(a_k)) / T) - Q(s, a)`` per state, the sampled actions along dim -2.

    ``q_sampled`` and ``log_density`` are (..., K, B), ``q_data`` (..., B); the importance weights ``1 / q``
    make the logsumexp an estimate of ``log E_{a ~ Uniform}[exp Q(s, a)]`` plus a constant, CQL(H)'s
    regulariser."""
    lse = temperature * torch.logsumexp((q_sampled - log_density) / temperature, dim=-2)
    return lse - q_data


class CQL(OfflineLearner):
    """Trains a tanh-Gaussian ``policy`` from a data set; :meth:`train` runs gradient steps, no env needed."""

    name = "cql"
    stat_keys = ("critic1_loss", "critic2_loss", "cql_term", "logsumexp_mean", "q_data_mean", "alpha", "entropy",
                 "actor_loss")
    saved = ("policy", "log_std_head", "q", "q_target", "log_alpha", "opt_q", "opt_pi", "opt_alpha")

    def __init__(self, data: TransitionData, action_low: list[float], action_high: list[float], config: CQLConfig,
                 device: torch.device | str = "cpu", total_steps: int = 1_000_000) -> None:
        super().__init__(config, device, total_steps)
        self.policy = make_actor(data, action_low, action_high, config.hidden).to(self.device)
        self.data = ReplayData(data, self.policy, self.device)
        self.act_dim = data.act_dim
        self.log_std_head = nn.Linear(config.hidden[-1], data.act_dim).to(self.device)
        self.q = Ensemble(2, data.obs_dim + data.act_dim, 1, config.hidden).to(self.device)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.log_alpha = torch.zeros((), device=self.device, requires_grad=True)
        self.opt_q = adam(self.q.parameters(), config.critic_lr)
        self.opt_pi = adam([*self.policy.mu.parameters(), *self.log_std_head.parameters()], config.lr)
        self.opt_alpha = adam([self.log_alpha], config.lr)

    def sample(self, s: Tensor, gen: torch.Generator, n: int | None = None) -> tuple[Tensor, Tensor]:
        """``a = tanh(mean + std eps)`` at states ``s`` (B, d) and its log density; ``n``: n draws, (n, B, m)."""
        mu = self.policy.mu
        h = mu[:-2](s)
        mean, log_std = mu[-2](h), self.log_std_head(h).clamp(LOG_STD_MIN, LOG_STD_MAX)
        shape = tuple(mean.shape) if n is None else (n, *mean.shape)
        eps = self.normal(shape, gen)
        u = mean + log_std.exp() * eps
        return torch.tanh(u), tanh_gaussian_log_prob(eps, log_std, u)

    def q_at(self, s: Tensor, a: Tensor) -> Tensor:
        """Both critics at the actions ``a`` (K, B, m) of the states ``s`` (B, d): (2, K, B)."""
        k, b = a.shape[0], a.shape[1]
        x = torch.cat([s.expand(k, *s.shape), a], dim=-1).reshape(k * b, -1)
        return self.q(x).reshape(2, k, b)

    def update(self, b: Batch, gen: torch.Generator) -> dict[str, Tensor]:
        cfg = self.config
        # policy and entropy weight (SAC)
        a_pi, logp_pi = self.sample(b.s, gen)
        alpha = self.log_alpha.exp().detach()
        alpha_loss = -(self.log_alpha * (logp_pi.detach() - self.act_dim)).mean()
        q_pi = self.q(torch.cat([b.s, a_pi], dim=1)).min(0).values.squeeze(-1)
        actor_loss = (alpha * logp_pi - q_pi).mean()
        params = [*self.policy.mu.parameters(), *self.log_std_head.parameters()]
        for p, g in zip(params, torch.autograd.grad(actor_loss, params), strict=True):
            p.grad = g
        self.opt_pi.step()
        self.opt_alpha.zero_grad()
        alpha_loss.backward()
        self.opt_alpha.step()
        # critics: TD to the clipped double-Q target plus the conservative term
        n = cfg.cql_actions
        with torch.no_grad():
            a2, _ = self.sample(b.s2, gen)
            q_next = self.q_target(torch.cat([b.s2, a2], dim=1)).min(0).values.squeeze(-1)
            target = b.r + cfg.gamma * (1 - b.done) * q_next
            a_unif = torch.rand((n, *b.a.shape), generator=gen).to(self.device) * 2 - 1
            a_cur, logp_cur = self.sample(b.s, gen, n)
            a_nxt, logp_nxt = self.sample(b.s2, gen, n)
            log_q = torch.cat([torch.full_like(logp_cur, -self.act_dim * math.log(2.0)), logp_cur, logp_nxt])
        q_data = self.q(torch.cat([b.s, b.a], dim=1)).squeeze(-1)
        q_sampled = self.q_at(b.s, torch.cat([a_unif, a_cur, a_nxt]))
        gap = conservative_gap(q_sampled, log_q, q_data, cfg.cql_temperature)
        td = ((q_data - target) ** 2).mean(1)
        cql = cfg.cql_weight * gap.mean(1)
        losses = td + cql
        self.opt_q.zero_grad()
        losses.sum().backward()
        self.opt_q.step()
        polyak(self.q_target, self.q, cfg.tau)
        return {"critic1_loss": losses[0].detach(), "critic2_loss": losses[1].detach(), "cql_term": cql.mean().detach(),
                "logsumexp_mean": (gap + q_data).mean().detach(), "q_data_mean": q_data.mean().detach(),
                "alpha": alpha, "entropy": -logp_pi.mean().detach(), "actor_loss": actor_loss.detach()}
