"""``mood fit-flow``: fit the (causal) normalizing flow F to the data set's tuples by maximum likelihood.

Training minimises ``-log p(z + eps)`` over standardised tuples ``z`` with small
Gaussian noise ``eps ~ N(0, noise^2)`` (default 0.05): near-deterministic dynamics
otherwise make the density degenerate (the likelihood runs away and the inverse
becomes useless; docs/design.md has the measurement). Adam's weight decay is the paper's weight
regularisation. Each epoch logs the clean train and held-out log-likelihood per tuple.

Without ``--graph`` (MOOD-RL) the flow is masked by the complete time-ordered DAG
(:func:`mood_cli.graphs.complete.complete_graph`), so it differs from MOOD-CRL only by the causal
graph's missing edges; ``order="alternating"`` is the unmasked ablation (layers alternating the
natural and reversed variable order). ``target`` is what the flow models of the next state:
``delta`` (``d = s' - s``, sheared inside the flow) or ``next`` (``s'``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from mood_cli.core.artifacts import check_output_path, provenance, save_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.core.fitting import batched, fit, resolve_device
from mood_cli.core.stage import StageRun
from mood_cli.data.datasets import TransitionData, load_dataset
from mood_cli.graphs.complete import complete_graph
from mood_cli.graphs.format import CausalGraph, load_graph
from mood_cli.models.flows import TARGETS, TupleFlow
from mood_cli.models.layers import ACTIVATIONS, standardization
from mood_cli.stages.configs import FitFlowConfig

__all__ = ["FitFlowConfig", "FitFlowResult", "run_fit_flow", "QUANTILES", "ORDERS"]

QUANTILES = (0.001, 0.01, 0.05, 0.1)
ORDERS = ("complete", "alternating")  # the no-graph flow: the complete DAG's mask, or no mask (ablation)


@dataclass
class FitFlowResult:
    output: Path
    train_loglik: float
    holdout_loglik: float
    passes: int
    logp_quantiles: dict[str, float]


def _check(cfg: FitFlowConfig) -> None:
    if cfg.epochs < 1 or cfg.batch_size < 1:
        raise MoodError("--epochs and --batch-size must be at least 1")
    if not 0 < cfg.min_slope < 1:
        raise MoodError(f"--min-slope must lie in (0, 1), got {cfg.min_slope}")
    if not 0 <= cfg.holdout < 1:
        raise MoodError(f"--holdout must be in [0, 1), got {cfg.holdout}")
    if cfg.graph is not None and cfg.no_graph:
        raise MoodError("give --graph GRAPH.yaml (MOOD-CRL) or --no-graph (MOOD-RL), not both or neither")
    if cfg.activation not in ACTIVATIONS:
        raise MoodError(f"unknown --activation '{cfg.activation}': choose one of {', '.join(ACTIVATIONS)}")
    if cfg.target not in TARGETS:
        raise MoodError(f"unknown --target '{cfg.target}': choose one of {', '.join(TARGETS)}")
    if cfg.order is not None and (cfg.graph is not None or cfg.order not in ORDERS):
        raise MoodError(f"--order '{cfg.order}' is for --no-graph flows and one of {', '.join(ORDERS)}: "
                        "drop it with --graph")


def _load(cfg: FitFlowConfig) -> tuple[TransitionData, CausalGraph | None]:
    """The data set and the graph, checked against each other."""
    data = load_dataset(cfg.data)
    graph = load_graph(cfg.graph) if cfg.graph else None
    if graph is not None:
        graph.check_dims(data.obs_dim, data.act_dim, f"data set {cfg.data}")
        if graph.env and data.env_id and graph.env != data.env_id:
            raise MoodError(f"graph {cfg.graph} is for {graph.env} but {cfg.data} was collected on "
                            f"{data.env_id}: pass the graph of that env")
    return data, graph


def _holdout_split(cfg: FitFlowConfig, x: torch.Tensor, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    """(held-out, train) tuples: a seeded random ``holdout`` fraction is held out."""
    gen = torch.Generator().manual_seed(cfg.seed)
    perm = torch.randperm(len(x), generator=gen).to(device)
    n_hold = int(len(x) * cfg.holdout)
    hold, train = x[perm[:n_hold]], x[perm[n_hold:]]
    if len(train) < 2:
        raise MoodError(f"{cfg.data} has too few transitions ({len(x)}) to fit a flow")
    return hold, train


def _adjacency(cfg: FitFlowConfig, data: TransitionData, graph: CausalGraph | None) -> torch.Tensor | None:
    """The flow's mask: the graph's, else the complete time-ordered DAG's, else none (``--order alternating``)."""
    if graph is not None:
        return graph.adjacency()
    if (cfg.order or "complete") == "complete":
        n, m = data.obs_dim, data.act_dim
        return complete_graph([f"s{i}" for i in range(n)], [f"a{j}" for j in range(m)]).adjacency()
    return None


def run_fit_flow(cfg: FitFlowConfig) -> FitFlowResult:
    _check(cfg)
    out = check_output_path(cfg.output, [cfg.data])
    device = resolve_device(cfg.device)
    data, graph = _load(cfg)
    torch.manual_seed(cfg.seed)
    x = torch.as_tensor(data.tuples(), device=device)
    hold, train = _holdout_split(cfg, x, device)
    flow = TupleFlow(x.shape[1], _adjacency(cfg, data, graph), cfg.transforms, cfg.hidden, cfg.activation,
                     target=cfg.target, obs_dim=data.obs_dim, min_slope=cfg.min_slope).to(device)
    mean, std = standardization(flow.shear(train))
    flow.mean.copy_(mean)
    flow.std.copy_(std)
    run = StageRun(out, asdict(cfg), cfg.resume, cfg.quiet)
    last = _train(cfg, run, flow, train, hold, device)
    flow.eval()
    ll_all = batched(flow.log_prob, train)
    if not torch.isfinite(ll_all).all():
        raise MoodError("the fitted flow gives non-finite log-likelihoods: raise --noise or lower --lr")
    qs = {str(q): torch.quantile(ll_all[:1_000_000].double(), q).item() for q in QUANTILES}
    prov = provenance("fit-flow", asdict(cfg), {"data": cfg.data, **({"graph": cfg.graph} if cfg.graph else {})})
    blob = {
        **flow.to_checkpoint(),
        "graph": graph.to_dict() if graph is not None else None,
        "order": None if graph is not None else (cfg.order or "complete"),
        "env_id": data.env_id,
        "obs_dim": data.obs_dim,
        "act_dim": data.act_dim,
        "data_sha256": prov["inputs"]["data"]["sha256"],
        "logp_quantiles": qs,
        "metrics": dict(last),
        "provenance": prov,
    }
    save_checkpoint(out, "flow", blob)
    res = FitFlowResult(out, last["train_loglik"], last["holdout_loglik"], flow.passes, qs)
    run.finish(res)
    return res


def _train(cfg: FitFlowConfig, run: StageRun, flow: TupleFlow, train: torch.Tensor, hold: torch.Tensor,
           device: torch.device) -> dict[str, float]:
    """Maximum likelihood on noisy standardised tuples; one metrics row per epoch. Returns the last row."""
    z_train = flow.standardize(train)
    ev_train, ev_hold = train[:cfg.eval_rows], hold[:cfg.eval_rows]
    last: dict[str, float] = {}
    if run.state is not None:
        flow.load_state_dict(run.state["model"])
        last.update(run.state["last"])
    run.open()
    run.log(f"{len(train)} train / {len(hold)} held-out tuples of dimension {train.shape[1]}; "
            f"inverse passes per layer: {flow.passes}")

    def loss_fn(rows: torch.Tensor) -> torch.Tensor:
        z = z_train[rows]
        return -flow.log_prob_standardized(z + cfg.noise * torch.randn_like(z)).mean()

    def on_epoch(epoch: int, loss: float) -> None:
        with torch.no_grad():
            ll_tr = flow.log_prob(ev_train).mean().item()
            ll_ho = flow.log_prob(ev_hold).mean().item() if len(ev_hold) else float("nan")
        last.update(epoch=epoch, loss=loss, train_loglik=ll_tr, holdout_loglik=ll_ho)
        run.metric(dict(last))
        bar.advance(1, f"loglik train {ll_tr:8.3f} held-out {ll_ho:8.3f}")

    checkpoint = run.fit_checkpoint(lambda: {"model": flow.state_dict(), "last": dict(last)})
    with run.progress("fit-flow", cfg.epochs) as bar:
        fit(loss_fn, flow.parameters(), len(train), cfg.epochs, cfg.batch_size, cfg.lr, cfg.weight_decay,
            cfg.seed, on_epoch, device, checkpoint, cfg.checkpoint_every, run.fit_state)
    return last
