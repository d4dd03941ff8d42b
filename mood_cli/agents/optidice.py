r"""OptiDICE (Lee et al. 2021), soft chi-square, model-free and fully offline.

It estimates the stationary distribution correction :math:`w(s, a) = d^\pi / d^D` by
minimising, over the Lagrange multipliers :math:`\nu(s)` and the normaliser :math:`\lambda`,

.. math:: (1 - \gamma) E_{p_0}[\nu(s_0)] + \lambda + \alpha E_D\big[f^*\big((e_\nu - \lambda)/\alpha\big)\big],
   \quad e_\nu = r + \gamma (1 - d) \nu(s') - \nu(s),

with :math:`f^*(y) = e^y - 1` for :math:`y < 0` and :math:`y^2/2 + y` otherwise; then
:math:`w^* = \mathrm{ELU}((e - \lambda)/\alpha) + 1`. An e-network fits
:math:`E[e_\nu | s, a]` so the weights depend on (s, a) only, and the policy is extracted by
weighted behaviour cloning, :math:`\max_\pi E_D[w^*(s, a) \log \pi(a | s)]`.
Observations are standardised, rewards standardised then scaled by 0.1, p0 is the
data's episode start states, as in the OptiDICE paper's official implementation.
Each call of :meth:`OptiDICE.train` reports the mean over its steps of the three losses, the
normaliser :math:`\lambda` and the mean, standard deviation and maximum of the weights ``w``.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as F

from mood_cli.agents.configs import OptiDICEConfig
from mood_cli.agents.policy import GaussianPolicy
from mood_cli.data.datasets import TransitionData
from mood_cli.models.layers import mlp, standardization

__all__ = ["OptiDICEConfig", "OptiDICE", "soft_chi2_conjugate"]


def soft_chi2_conjugate(y: Tensor) -> Tensor:
    """f*(y) of the soft chi-square divergence."""
    return torch.where(y < 0, torch.exp(y.clamp(max=0)) - 1, 0.5 * y**2 + y)


class OptiDICE:
    """Trains ``policy`` from a data set; :meth:`train` runs gradient steps, no env needed."""

    name = "optidice"
    stat_keys = ("nu_loss", "e_loss", "policy_loss", "w_mean", "w_std", "w_max", "lambda")

    def __init__(self, policy: GaussianPolicy, data: TransitionData, config: OptiDICEConfig,
                 device: torch.device | str = "cpu") -> None:
        self.policy, self.config, self.device = policy, config, torch.device(device)
        t = {k: torch.as_tensor(getattr(data, k), device=device) for k in
             ("observations", "actions", "rewards", "next_observations", "terminals")}
        mean, std = standardization(t["observations"])
        self.mean, self.std = mean, std
        with torch.no_grad():  # the policy sees the data's fixed normalisation
            policy.norm.mean.copy_(mean)
            policy.norm.var.copy_(std**2)
            policy.norm.count.fill_(float(len(data)))
        self.s = (t["observations"] - mean) / std
        self.s2 = (t["next_observations"] - mean) / std
        self.obs = t["observations"]
        r = t["rewards"]
        self.r = (r - r.mean()) / (r.std() + 1e-8) * config.reward_scale
        self.done = t["terminals"].float()
        low, high = policy.low.to(device), policy.high.to(device)
        self.raw = (2 * (t["actions"] - low) / (high - low) - 1).clamp(-1, 1)
        self.s0 = self.s[torch.as_tensor(data.step_index == 0, device=device)]
        n, m = data.obs_dim, data.act_dim
        self.nu = mlp(n, 1, config.hidden, "relu").to(device)
        self.e_net = mlp(n + m, 1, config.hidden, "relu").to(device)
        self.lam = torch.zeros((), device=device, requires_grad=True)
        self.opt_nu = torch.optim.Adam([*self.nu.parameters(), self.lam], lr=config.lr)
        self.opt_e = torch.optim.Adam(self.e_net.parameters(), lr=config.lr)
        self.opt_pi = torch.optim.Adam(policy.parameters(), lr=config.lr)

    def train(self, steps: int, gen: torch.Generator) -> dict[str, float]:
        cfg = self.config
        out = dict.fromkeys(self.stat_keys, 0.0)
        for _ in range(steps):
            i = torch.randint(len(self.s), (cfg.batch_size,), generator=gen).to(self.device)
            j = torch.randint(len(self.s0), (cfg.batch_size,), generator=gen).to(self.device)
            nu_s, nu_s2 = self.nu(self.s[i]).squeeze(-1), self.nu(self.s2[i]).squeeze(-1)
            e = self.r[i] + cfg.gamma * (1 - self.done[i]) * nu_s2 - nu_s
            nu_loss = ((1 - cfg.gamma) * self.nu(self.s0[j]).mean() + self.lam
                       + cfg.alpha * soft_chi2_conjugate((e - self.lam) / cfg.alpha).mean())
            self.opt_nu.zero_grad()
            nu_loss.backward()
            self.opt_nu.step()
            sa = torch.cat([self.s[i], self.raw[i]], dim=1)
            e_pred = self.e_net(sa).squeeze(-1)
            e_loss = ((e_pred - e.detach()) ** 2).mean()
            self.opt_e.zero_grad()
            e_loss.backward()
            self.opt_e.step()
            with torch.no_grad():
                w = F.elu((self.e_net(sa).squeeze(-1) - self.lam) / cfg.alpha) + 1
            policy_loss = -(w * self.policy.log_prob(self.obs[i], self.raw[i])).mean()
            self.opt_pi.zero_grad()
            policy_loss.backward()
            self.opt_pi.step()
            for k, v in (("nu_loss", nu_loss), ("e_loss", e_loss), ("policy_loss", policy_loss),
                         ("w_mean", w.mean()), ("w_std", w.std(unbiased=False)), ("w_max", w.max()),
                         ("lambda", self.lam)):
                out[k] += v.item() / steps
        return out

    def state_dict(self) -> dict:
        return {"policy": self.policy.state_dict(), "nu": self.nu.state_dict(), "e_net": self.e_net.state_dict(),
                "lam": self.lam.detach().clone(), "opt_nu": self.opt_nu.state_dict(),
                "opt_e": self.opt_e.state_dict(), "opt_pi": self.opt_pi.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        for name in ("policy", "nu", "e_net", "opt_nu", "opt_e", "opt_pi"):
            getattr(self, name).load_state_dict(state[name])
        with torch.no_grad():
            self.lam.copy_(state["lam"])
