r"""A termination rule learned from the data: a small classifier of ``terminals`` on the next state.

Where neither mood's built-in table nor an env spec gives an env's termination rule, ``fit-mapper``
fits

.. math:: p(\text{done} \mid s') = \sigma\big(f_\theta((s' - \mu) / \sigma_{s'})\big), \qquad
          \text{done} \iff p > 1/2

by binary cross-entropy on the data's ``(s', terminals)`` rows, the terminal rows weighted by
``#negative / #positive`` (terminals are rare: one row per episode at most), with Adam at 3e-3 for
two thirds of the epochs and 3e-4 for the last third, then moves the decision
threshold to the logit that maximises F1 on the training rows. A seeded fifth of the rows is held
out to measure precision and recall. The classifier goes into the world checkpoint (plain tensors
and its config); :meth:`~mood_cli.models.worlds.base.WorldModel.step` ORs it with the non-finite check.
Data without terminal rows gets no termination at all.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from mood_cli.core.fitting import fit
from mood_cli.models.layers import mlp, standardization

__all__ = ["TerminationClassifier", "fit_termination", "termination_rule", "TERMINATION_MODES"]

TERMINATION_MODES = ("auto", "learn")


class TerminationClassifier(nn.Module):
    """``logit(p(done | s'))`` from a standardised next state; :meth:`terminated` thresholds it at 1/2."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...] | list[int] = (64, 64), activation: str = "tanh") -> None:
        super().__init__()
        self.config = {"obs_dim": obs_dim, "hidden": list(hidden), "activation": activation}
        self.register_buffer("mean", torch.zeros(obs_dim))
        self.register_buffer("std", torch.ones(obs_dim))
        self.register_buffer("threshold", torch.zeros(()))  # the decision logit
        self.net = mlp(obs_dim, 1, hidden, activation)

    def forward(self, s_next: Tensor) -> Tensor:
        return self.net((s_next - self.mean) / self.std).squeeze(-1)

    @torch.no_grad()
    def terminated(self, s_next: Tensor) -> Tensor:
        """(B,) bool: the classifier says the episode ends at ``s_next``."""
        return self(s_next) > self.threshold

    def to_checkpoint(self) -> dict[str, Any]:
        return {"config": dict(self.config), "state": {k: v.detach().cpu() for k, v in self.state_dict().items()}}

    @classmethod
    def from_checkpoint(cls, blob: dict[str, Any]) -> TerminationClassifier:
        clf = cls(**blob["config"])
        clf.load_state_dict(blob["state"])
        return clf


def _scores(pred: Tensor, true: Tensor) -> dict[str, float]:
    tp = int((pred & true).sum())
    fp, fn = int((pred & ~true).sum()), int((~pred & true).sum())
    nan = float("nan")
    return {"precision": tp / (tp + fp) if tp + fp else nan, "recall": tp / (tp + fn) if tp + fn else nan,
            "held_out_rows": int(len(true)), "held_out_terminals": int(true.sum())}


def _best_threshold(logits: Tensor, true: Tensor) -> float:
    """The logit cut that maximises F1 = 2 TP / (2 TP + FP + FN) on the given rows."""
    order = torch.argsort(logits, descending=True)
    hits = true[order].double().cumsum(0)  # TP when the cut keeps the top k + 1 rows
    k = torch.arange(1, len(order) + 1, device=logits.device, dtype=torch.double)
    f1 = 2 * hits / (k + true.sum())
    best = int(torch.argmax(f1))
    nxt = logits[order[best + 1]] if best + 1 < len(order) else logits[order[best]] - 1
    return float((logits[order[best]] + nxt) / 2)


def fit_termination(s_next: np.ndarray, terminals: np.ndarray, epochs: int, seed: int,
                    device: torch.device | str = "cpu", holdout: float = 0.2, hidden: tuple[int, ...] = (64, 64),
                    activation: str = "tanh") -> tuple[TerminationClassifier, dict[str, float]]:
    """Fit the classifier on ``1 - holdout`` of the rows (a seeded split); precision and recall on the rest."""
    gen = torch.Generator().manual_seed(seed)
    n = len(terminals)
    perm = torch.randperm(n, generator=gen)
    k = max(1, int(round(holdout * n))) if n > 1 else 0
    test, train = perm[:k], perm[k:]
    x = torch.as_tensor(s_next, dtype=torch.float32, device=device)
    y = torch.as_tensor(np.asarray(terminals, dtype=np.float32), device=device)
    torch.manual_seed(seed)
    clf = TerminationClassifier(x.shape[1], hidden, activation).to(device)
    tr = train.to(device)
    mean, std = standardization(x[tr])
    clf.mean.copy_(mean)
    clf.std.copy_(std)
    pos = float(y[tr].sum())
    loss = nn.BCEWithLogitsLoss(pos_weight=torch.tensor((len(train) - pos) / max(pos, 1.0), device=device))

    def loss_fn(rows: Tensor) -> Tensor:
        idx = tr[rows]
        return loss(clf(x[idx]), y[idx])

    for part, lr in ((epochs - epochs // 3, 3e-3), (epochs // 3, 3e-4)):  # then a tenth of the step: a sharper cut
        if part:
            fit(loss_fn, clf.parameters(), len(train), part, 512, lr, 0.0, seed, lambda e, v: None, device)
    clf.eval()
    with torch.no_grad():
        clf.threshold.fill_(_best_threshold(clf(x[tr]), y[tr].bool()))
    te = test.to(device)
    scores = _scores(clf.terminated(x[te]).cpu(), y[te].bool().cpu()) | {"train_rows": len(train)}
    return clf.cpu(), scores


def termination_rule(facts: dict[str, Any], s_next: np.ndarray, terminals: np.ndarray, mode: str, epochs: int,
                     seed: int, device: torch.device | str, log: Callable[[str], None]
                     ) -> tuple[dict[str, Any] | None, dict[str, Any]]:
    """Settle a world's termination rule in place in ``facts``: known, learned, or none.

    ``mode`` ``auto`` keeps a known rule (built-in or env spec) and learns one only where none is
    known; ``learn`` always learns (to measure the classifier against a known rule). Returns the
    classifier's checkpoint (``None`` when nothing was learned) and a summary for ``result.json``.
    """
    if mode == "auto" and facts.get("termination") is not None:
        log(f"termination rule ({facts.get('termination_source', 'built-in')}): {facts['termination']}")
        return None, {"source": facts.get("termination_source", "built-in"), "rule": facts["termination"]}
    facts["termination"] = []
    if not np.asarray(terminals).any():
        facts["termination_source"] = "none: the data has no terminal rows"
        log("no termination: the data has no terminal rows, so model episodes end only at the time limit or "
            "on a non-finite state")
        return None, {"source": facts["termination_source"]}
    clf, scores = fit_termination(s_next, terminals, epochs, seed, device)
    facts["termination_source"] = "learned"
    log(f"termination learned from {int(np.sum(terminals))} terminal rows: held-out precision "
        f"{scores['precision']:.4f}, recall {scores['recall']:.4f} ({scores['held_out_terminals']} terminals in "
        f"{scores['held_out_rows']} held-out rows)")
    return clf.to_checkpoint(), {"source": "learned", **scores}
