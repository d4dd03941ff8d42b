r"""MOPO's world (Yu et al. 2020): a Gaussian ensemble with elites and an uncertainty-penalised reward.

Each member ``i`` predicts :math:`\mathcal N(\mu_i, \sigma_i^2)` over the standardised
target ``(s' - s, r)`` from the standardised ``(s, a)``, trained by Gaussian NLL with
learned soft bounds on the log-variance. A step samples from one random elite per row and
returns the penalised reward

.. math:: \tilde r = r - \lambda \max_{i \in \text{elites}} \|\sigma_i(s, a)\|_2

(``sigma`` in the unstandardised target scale, as in the official code). The ensemble has
no density over tuples, so ``log_p = +inf`` and MOPO's conservatism comes only from the
penalty. Architectures: ``published`` (7 members, 5 elites, 4 x 200, swish) and ``paper``
(the MOOD paper's appendix: 1 member of 4 x 512, ELU).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from mood_cli.core.errors import MoodError
from mood_cli.core.fitting import loop_state, restore_loop
from mood_cli.models.layers import ACTIVATIONS
from mood_cli.models.worlds.base import WorldModel
from mood_cli.models.worlds.mlp import mlp_targets

__all__ = ["EnsembleLinear", "GaussianEnsemble", "MopoWorld", "fit_ensemble", "ARCHITECTURES"]

ARCHITECTURES: dict[str, dict[str, Any]] = {
    "published": {"members": 7, "elites": 5, "hidden": [200, 200, 200, 200], "activation": "silu"},
    "paper": {"members": 1, "elites": 1, "hidden": [512, 512, 512, 512], "activation": "elu"},
}


class EnsembleLinear(nn.Module):
    """E independent linear layers applied in one batched matmul: (E, B, in) -> (E, B, out)."""

    def __init__(self, members: int, inp: int, out: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(members, inp, out))
        self.bias = nn.Parameter(torch.zeros(members, 1, out))
        nn.init.trunc_normal_(self.weight, std=1 / (2 * math.sqrt(inp)))

    def forward(self, x: Tensor) -> Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


class GaussianEnsemble(nn.Module):
    """Members output a mean and a log-variance bounded softly in [min_logvar, max_logvar]."""

    def __init__(self, inp: int, out: int, members: int, hidden: list[int], activation: str) -> None:
        super().__init__()
        act = ACTIVATIONS[activation]
        sizes = [inp, *hidden]
        layers: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:], strict=True):
            layers += [EnsembleLinear(members, a, b), act()]
        self.body = nn.Sequential(*layers)
        self.head = EnsembleLinear(members, sizes[-1], 2 * out)
        self.max_logvar = nn.Parameter(torch.full((out,), 0.5))
        self.min_logvar = nn.Parameter(torch.full((out,), -10.0))
        self.members = members

    def forward(self, x: Tensor) -> tuple[Tensor, Tensor]:
        """x: (E, B, in) or (B, in) -> mean, logvar of shape (E, B, out)."""
        if x.dim() == 2:
            x = x.expand(self.members, *x.shape)
        mean, logvar = self.head(self.body(x)).chunk(2, dim=-1)
        logvar = self.max_logvar - F.softplus(self.max_logvar - logvar)
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return mean, logvar

    def nll(self, x: Tensor, y: Tensor) -> Tensor:
        """Mean Gaussian NLL over members and rows plus the log-variance bound regulariser."""
        mean, logvar = self(x)
        loss = (((mean - y) ** 2) * torch.exp(-logvar) + logvar).mean()
        return loss + 0.01 * (self.max_logvar.sum() - self.min_logvar.sum())


class MopoWorld(WorldModel):
    """The ensemble as a world: sample a random elite per row, penalise the reward."""

    kind = "mopo"

    def __init__(self, facts: dict[str, Any], architecture: str = "published", penalty: float = 1.0,
                 elites: list[int] | None = None, stats: dict[str, Tensor] | None = None) -> None:
        super().__init__(facts)
        arch = ARCHITECTURES[architecture]
        n, m = self.obs_dim, self.act_dim
        self.config = {"architecture": architecture, "penalty": float(penalty)}
        self.ensemble = GaussianEnsemble(n + m, n + 1, arch["members"], arch["hidden"], arch["activation"])
        self.register_buffer("elites", torch.as_tensor(elites if elites is not None else
                                                       list(range(arch["elites"])), dtype=torch.long))
        self.register_io_stats(stats)
        self.penalty = float(penalty)

    def standardize_input(self, s: Tensor, a: Tensor) -> Tensor:
        return (torch.cat([s, a], dim=1) - self.in_mean) / self.in_std

    def draw(self, n: int, generator: torch.Generator | None) -> tuple[Tensor, ...]:
        """Per row: the elite it samples from and the standard normal noise of its sample."""
        device = self.elites.device
        pick = torch.randint(len(self.elites), (n,), device=device, generator=generator)
        return pick, torch.randn((n, self.obs_dim + 1), device=device, generator=generator)

    def predict(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        return self.predict_drawn(s, a, self.draw(s.shape[0], self.generator))[:3]

    def predict_drawn(self, s: Tensor, a: Tensor, drawn: tuple[Tensor, ...]) -> tuple[Tensor, Tensor, Tensor, None]:
        pick, eps = drawn
        mean, logvar = self.ensemble(self.standardize_input(s, a))
        mean, std = mean[self.elites], torch.exp(0.5 * logvar[self.elites])  # (K, B, n + 1)
        rows = torch.arange(s.shape[0], device=s.device)
        sample = mean[pick, rows] + std[pick, rows] * eps
        out = sample * self.out_std + self.out_mean
        uncertainty = (std * self.out_std).norm(dim=-1).amax(0)
        reward = out[:, -1] - self.penalty * uncertainty
        return s + out[:, :-1], reward, torch.full_like(reward, float("inf")), None

    def predict_mean(self, s: Tensor, a: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        mean, _ = self.ensemble(self.standardize_input(s, a))
        out = mean[self.elites].mean(0) * self.out_std + self.out_mean
        return s + out[:, :-1], out[:, -1], torch.full_like(out[:, -1], float("inf"))

    def to_checkpoint(self) -> dict[str, Any]:
        return {"world_kind": self.kind, "facts": self.facts, "mopo_config": dict(self.config),
                "mopo_state": {k: v.detach().cpu() for k, v in self.state_dict().items()}}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> MopoWorld:
        world = cls(blob["facts"], **blob["mopo_config"], elites=blob["mopo_state"]["elites"].tolist())
        world.load_state_dict(blob["mopo_state"])
        return world



def fit_ensemble(world: MopoWorld, s: Tensor, a: Tensor, s_next: Tensor, r: Tensor, max_epochs: int,
                 batch_size: int, lr: float, weight_decay: float, seed: int,
                 on_epoch: Callable[[int, float, list[float]], None], patience: int = 5,
                 checkpoint: Callable[[dict[str, Any]], None] | None = None, every: int = 0,
                 restore: dict[str, Any] | None = None) -> dict[str, Any]:
    """Train with a holdout of min(20%, 1000) rows; stop after ``patience`` epochs without a >1%
    improvement of any member's holdout MSE; keep each member's best weights; pick the elites.

    Every ``every`` epochs ``checkpoint(state)`` receives the loop's state (the ensemble, its best
    weights and scores, the early-stopping count, the optimiser and the shuffling generator);
    passing it back as ``restore`` continues exactly where it stopped, as :func:`mood_cli.core.fitting.fit`.
    """
    x_all = torch.cat([s, a], dim=1)
    y_all = mlp_targets(s, s_next, r)
    gen = torch.Generator().manual_seed(seed)
    perm = torch.randperm(len(x_all), generator=gen).to(s.device)
    n_hold = min(int(0.2 * len(x_all)), 1000)
    if len(x_all) - n_hold < 2:
        raise MoodError("too few transitions to fit the MOPO ensemble: collect more data")
    tr, ho = perm[n_hold:], perm[:n_hold]
    world.set_io_stats(world.io_statistics(x_all[tr], y_all[tr]))
    x = (x_all - world.in_mean) / world.in_std
    y = (y_all - world.out_mean) / world.out_std
    ens = world.ensemble
    members = ens.members
    opt = torch.optim.Adam(ens.parameters(), lr=lr, weight_decay=weight_decay)
    best = [math.inf] * members
    best_state = {k: v.clone() for k, v in ens.state_dict().items()}
    stale, epoch = 0, 0
    if restore is not None:
        ens.load_state_dict(restore["ensemble"])
        epoch = restore_loop(restore, opt, gen)
        best = list(restore["best"])
        best_state = {k: v.to(s.device) for k, v in restore["best_state"].items()}  # load_resume maps to the CPU
        stale = int(restore["stale"])

    def holdout_mse() -> list[float]:
        with torch.no_grad():
            mean, _ = ens(x[ho] if n_hold else x[tr[:1000]])
            target = y[ho] if n_hold else y[tr[:1000]]
            return ((mean - target) ** 2).mean(dim=(1, 2)).tolist()

    while epoch < max_epochs:
        epoch += 1
        loss = _train_epoch(ens, opt, x, y, tr, batch_size, gen, epoch)
        mse = holdout_mse()
        improved = _keep_best(ens, mse, best, best_state)
        on_epoch(epoch, loss, mse)
        stale = 0 if improved else stale + 1
        if stale >= patience:
            break
        if checkpoint is not None and every > 0 and epoch % every == 0 and epoch < max_epochs:
            checkpoint({**loop_state(epoch, opt, gen), "stale": stale, "best": list(best),
                        "best_state": best_state, "ensemble": ens.state_dict()})
    ens.load_state_dict(best_state)
    final = holdout_mse()
    k = len(world.elites)
    world.elites = torch.as_tensor(sorted(range(members), key=lambda i: final[i])[:k], device=s.device)
    return {"epochs": epoch, "holdout_mse": final, "elites": world.elites.tolist(), "holdout_rows": n_hold}


def _train_epoch(ens: GaussianEnsemble, opt: torch.optim.Optimizer, x: Tensor, y: Tensor, tr: Tensor,
                 batch_size: int, gen: torch.Generator, epoch: int) -> float:
    """One pass over the training rows, each member in its own seeded order; the mean NLL."""
    n_tr = len(tr)
    idx = torch.stack([tr[torch.randperm(n_tr, generator=gen).to(x.device)] for _ in range(ens.members)])
    total = 0.0
    for start in range(0, n_tr, batch_size):
        rows = idx[:, start:start + batch_size]
        loss = ens.nll(x[rows], y[rows])
        if not torch.isfinite(loss):
            raise MoodError(f"the MOPO ensemble diverged at epoch {epoch}: lower --lr")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        total += loss.item() * rows.shape[1]
    return total / n_tr


def _keep_best(ens: GaussianEnsemble, mse: list[float], best: list[float], best_state: dict[str, Tensor]) -> bool:
    """Keep the weights of every member whose holdout MSE improved by more than 1% (in place); whether any did."""
    improved = False
    state = ens.state_dict()
    for i, v in enumerate(mse):
        if (best[i] - v) / max(abs(best[i]), 1e-12) > 0.01 or best[i] == math.inf:
            best[i] = v
            improved = True
            for k, t in state.items():
                if t.dim() >= 1 and t.shape[0] == ens.members and k not in ("max_logvar", "min_logvar"):
                    best_state[k][i] = t[i].detach().clone()
                elif k in ("max_logvar", "min_logvar"):
                    best_state[k] = t.detach().clone()
    return improved
