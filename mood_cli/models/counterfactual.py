r"""Counterfactual and interventional queries on a fitted flow: abduction, action, prediction.

For a factual tuple ``x = (s, a, s', r)`` and an intervention ``do(x_I = v)`` on a set ``I`` of its variables,
the counterfactual of a causal normalizing flow ``F`` (``u = F(x)``, each ``u_i`` a function of ``x_i`` and
its ancestors) is, in the three steps of the structural-causal-model literature:

1. **abduction**: the exogenous noise of the factual tuple, :math:`u = F(x)`;
2. **action**: :math:`x^*_I = v`; every variable that is not a descendant of ``I`` keeps its factual
   value, :math:`x^*_j = x_j`;
3. **prediction**: the descendants are decoded with their own abducted noise, one topological generation
   ``g`` of the DAG at a time, the intervened values held fixed at every pass:

   .. math:: x^*_g = \big[F^{-1}(\hat u)\big]_g, \qquad
             \hat u_i = \begin{cases} F(x^*)_i & i \in I \\ u_i & i \notin I \end{cases}

   with ``x*`` re-encoded after each generation. Because the earlier generations are final when
   generation ``g`` is decoded, :math:`F_i(x^*) = u_i` holds for each of its variables given the
   counterfactual values of its parents, and an intervened variable between two others (a mediator
   clamped inside the descendants) gets its base coordinate from its own counterfactual parents.

The identity intervention (``v = x_I``) returns the factual tuple (up to the flow's round-off), and the
non-descendants of ``I`` are copied, so they are exact. Only the flow's data-space maps (``encode``,
``decode``, ``log_prob``) and its ``adjacency`` are used: a graph file's, or for ``--no-graph`` the complete
time-ordered DAG's (:mod:`mood_cli.graphs.complete`). A flow without an adjacency (the unmasked ablation,
``--order alternating``) is treated as masked by the complete DAG (every earlier variable a parent of every
later one): the same procedure, one variable per generation, though its alternating layers are not
triangular in that order, so it is then not the structural counterfactual.

The interventional query (no factual tuple) is a world's own prediction from ``(s*, a*)``
(:meth:`~mood_cli.models.worlds.base.WorldModel.interventional`). :func:`block_log_prob` gives the
factor ``log p(s, a)`` of the tuple density, which says whether ``(s, a*)`` lies in the data's support.
"""

from __future__ import annotations

import torch
from torch import Tensor

from mood_cli.models.flows import TupleFlow

__all__ = ["query_adjacency", "descendants", "generations", "counterfactual_tuple", "block_log_prob"]


def query_adjacency(flow: TupleFlow) -> Tensor:
    """The flow's adjacency (``A[i, j]``: ``x_j`` is a parent of ``x_i``), or the complete DAG without one."""
    if flow.adjacency is not None:
        return flow.adjacency.bool().cpu()
    D = int(flow.config["features"])
    return torch.ones(D, D, dtype=torch.bool).tril()


def descendants(adjacency: Tensor, nodes: list[int]) -> Tensor:
    """(D,) bool: ``nodes`` and every variable reachable from them along the DAG's edges."""
    A = adjacency.clone().bool()
    A.fill_diagonal_(False)
    reach = torch.zeros(len(A), dtype=torch.bool)
    reach[list(nodes)] = True
    while True:
        grown = reach | A[:, reach].any(1)
        if torch.equal(grown, reach):
            return reach
        reach = grown


def generations(adjacency: Tensor) -> list[list[int]]:
    """Topological generations of the DAG (Kahn), as lists of variable indices."""
    A = adjacency.clone().bool()
    A.fill_diagonal_(False)
    remaining = torch.ones(len(A), dtype=torch.bool)
    out = []
    while remaining.any():
        ready = remaining & ~A[:, remaining].any(1)
        if not ready.any():
            raise ValueError("the adjacency has a cycle")
        out.append(torch.nonzero(ready).flatten().tolist())
        remaining &= ~ready
    return out


@torch.no_grad()
def counterfactual_tuple(flow: TupleFlow, x: Tensor, do: dict[int, Tensor | float]) -> tuple[Tensor, Tensor]:
    """The counterfactual tuple ``x*`` of every factual row of ``x`` (B, D) under ``do`` and its ``log p``.

    ``do`` maps a variable index to its new value, a number or a (B,) tensor.
    """
    A = query_adjacency(flow)
    x = x.float()
    x_cf = x.clone()
    for i, v in do.items():
        x_cf[:, i] = torch.as_tensor(v, dtype=x.dtype, device=x.device)
    fixed = torch.zeros(x.shape[1], dtype=torch.bool)
    fixed[list(do)] = True
    todo = descendants(A, list(do)) & ~fixed
    if todo.any():
        u = flow.encode(x)
        clamp = fixed.to(x.device)
        for gen in generations(A):
            cols = [i for i in gen if todo[i]]
            if not cols:
                continue
            u_hat = torch.where(clamp, flow.encode(x_cf), u)
            x_cf[:, cols] = flow.decode(u_hat)[:, cols]
    return x_cf, flow.log_prob(x_cf)


def block_log_prob(flow: TupleFlow, x: Tensor, block: int) -> Tensor:
    r"""``log p(x_1..x_k)`` of the first ``k = block`` variables, (B,): a factor of the tuple density.

    When no variable of the block has a parent outside it (``s`` and ``a`` never have parents among
    ``s'`` and ``r``), ``u_{1..k}`` is a function of ``x_{1..k}`` alone with a triangular Jacobian, so
    the factor is the sum of the block's per-coordinate terms of one forward pass
    (:meth:`~mood_cli.models.flows.TupleFlow.log_prob_parts`):

    .. math:: \log p(x_{1..k}) = \sum_{i \le k} \log \mathcal N(u_i; 0, 1)
              + \log \left| \partial u_i / \partial x_i \right|

    (the remaining columns of ``x`` do not matter). Needs a masked flow (a graph file's or the complete
    DAG's): the unmasked ablation's alternating orders mix the block with the rest.
    """
    if flow.adjacency is None:
        raise ValueError("a flow without a graph has no factor log p(s, a)")
    if flow.adjacency[:block, block:].any():
        raise ValueError("the block has parents outside it")
    return flow.log_prob_parts(x.float())[:, :block].sum(1)
