r"""``mood fit-mapper``: fit a world model and write a self-contained world checkpoint.

``--kind flow`` (default) trains MOOD-CRL's base-space mapper G on a fitted flow;
``--kind mlp`` and ``--kind mopo`` fit the baselines directly on the data.

With ``U = F(x)`` and ``U~ = F(x~)`` computed once over the data (paper Algorithm 1),
G minimises the L1 loss :math:`\| U - G(\tilde U) \|_1` over the coordinates it predicts
(those of ``s'`` and ``r`` for a causal flow, all of them otherwise). The world
checkpoint holds the flow, G, the env's termination rule and time limit, the data's
episode start states and the default log-likelihood threshold ``c`` for each OOD score: the
``logp_quantile`` quantile of the training tuples' :math:`\log p(x)` (``tuple``) and of their
:math:`\log p(s', r \mid s, a)` (``transition``), and the 1% quantile of each factor of the
log density (log p(s), log p(a | s), log p(s', r | s, a)) that ``train-policy`` splits its cuts by.
Where the env's rule is unknown (not built in, no ``--env-spec``) it holds a classifier of
``terminals`` on ``s'`` learned from the data (:mod:`mood_cli.models.termination`), or no
termination when the data has no terminal rows.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from mood_cli.core.artifacts import check_output_path, load_checkpoint, provenance, save_checkpoint, sha256_file
from mood_cli.core.config import check_applicable
from mood_cli.core.errors import MoodError
from mood_cli.core.fitting import batched, fit, resolve_device
from mood_cli.core.stage import StageRun
from mood_cli.data.datasets import TransitionData, load_dataset
from mood_cli.envs.real import env_facts, resolve_env
from mood_cli.models.flows import TupleFlow
from mood_cli.models.layers import ACTIVATIONS
from mood_cli.models.termination import TERMINATION_MODES, termination_rule
from mood_cli.models.worlds.base import StateBox, WorldModel
from mood_cli.models.worlds.flow import FACTORS, FlowWorld, Mapper, factor_sums, perturbed
from mood_cli.models.worlds.mlp import MLP_TARGETS, MLPWorld, mlp_targets
from mood_cli.models.worlds.mopo import ARCHITECTURES, MopoWorld, fit_ensemble
from mood_cli.stages.configs import FitMapperConfig

__all__ = ["FitMapperConfig", "FitMapperResult", "run_fit_mapper", "one_step_errors", "format_errors",
           "FACTOR_QUANTILE", "AUTO_BOX_MARGIN", "box_margin"]

FACTOR_QUANTILE = 0.01  # each factor's own threshold, for the split of the cuts in train-policy's metrics


@dataclass
class FitMapperResult:
    output: Path
    errors: dict[str, dict[str, float]]
    logp_threshold: float | None
    kind: str = "flow"
    fit_summary: dict[str, Any] = field(default_factory=dict)
    termination: dict[str, Any] = field(default_factory=dict)


@torch.no_grad()
def one_step_errors(world: WorldModel, data: TransitionData, rows: int, device: torch.device) -> dict[str, float]:
    """Mean absolute one-step error of s' and r, and the copy-the-state baseline (s' = s, r = mean r).

    A non-finite or exploded prediction counts as ModelEnv treats it (s' = s, r = 0);
    ``finite_fraction`` is the share of usable predictions.
    """
    n = min(rows, len(data))
    idx = torch.linspace(0, len(data) - 1, n).long().numpy()  # index on the host: only these rows go to the device
    s, a, s2, r = (torch.as_tensor(col[idx], device=device)
                   for col in (data.observations, data.actions, data.next_observations, data.rewards))
    preds = [world.predict_mean(s[i:i + 8192], a[i:i + 8192]) for i in range(0, n, 8192)]
    p_s2 = torch.cat([p[0] for p in preds])
    p_r = torch.cat([p[1] for p in preds])
    ok = world.usable(p_s2, p_r)  # finite, not exploded, inside the world's box: the rows a ModelEnv keeps
    fin = ok.float().mean().item()
    p_s2, p_r = torch.where(ok[:, None], p_s2, s), torch.where(ok, p_r, torch.zeros_like(p_r))
    return {"s_next_mae": (p_s2 - s2).abs().mean().item(), "reward_mae": (p_r - r).abs().mean().item(),
            "copy_s_next_mae": (s - s2).abs().mean().item(),
            "copy_reward_mae": (r - r.mean()).abs().mean().item(), "finite_fraction": fin, "rows": n}


def format_errors(errors: dict[str, dict[str, float]]) -> list[str]:
    """One line per split: the model's one-step MAE next to the copy-the-state baseline.

    Unusable predictions are counted in rows, not as a percentage: 1 row in 20,000 would print as 100.0%.
    """
    def bad(e: dict[str, float]) -> str:
        k = round((1 - e["finite_fraction"]) * e["rows"])
        return f"   unusable predictions {k} of {int(e['rows'])} rows (scored as s' = s, r = 0)" if k else ""
    return [f"{split:5s} one-step MAE  s': {e['s_next_mae']:.5f} (copy-state {e['copy_s_next_mae']:.5f})"
            f"   r: {e['reward_mae']:.5f} (mean-reward {e['copy_reward_mae']:.5f})" + bad(e)
            for split, e in errors.items()]


def world_facts(data: TransitionData, cfg: FitMapperConfig, flow_env: str | None = None) -> dict[str, Any]:
    env_id = resolve_env(data.env_id or flow_env, cfg.env, cfg.env_module, cfg.data)
    facts = env_facts(env_id, cfg.env_spec)
    if (facts["obs_dim"], facts["act_dim"]) != (data.obs_dim, data.act_dim):
        raise MoodError(f"{env_id} has {facts['obs_dim']} observation and {facts['act_dim']} action dimensions "
                        f"but the data has {data.obs_dim} and {data.act_dim}: pass the env it was collected on")
    return facts


#: ``--state-box auto``: each world kind's support-box margin (None: no box). The flow worlds' 0.1 was chosen
#: on InvertedPendulum and Hopper, replicates 0 and 1, by their open-loop error alone (docs/model_accuracy.md,
#: "The diverging tail"); the baselines keep their published form.
AUTO_BOX_MARGIN: dict[str, float | None] = {"flow": 0.1, "mlp": None, "mopo": None}


def box_margin(cfg: FitMapperConfig) -> float | None:
    """``--state-box`` as a margin (a fraction of the range), or None for no box."""
    if cfg.state_box == "auto":
        return AUTO_BOX_MARGIN[cfg.kind]
    if cfg.state_box == "off":
        return None
    try:
        margin = float(cfg.state_box)
    except ValueError:
        margin = float("nan")
    if not margin >= 0 or margin == float("inf"):
        raise MoodError(f"--state-box {cfg.state_box!r} is not auto, off or a margin >= 0 (a fraction of the data's "
                        "range, e.g. 0.5)")
    return margin


def _check(cfg: FitMapperConfig) -> None:
    if cfg.kind not in BUILDERS:
        raise MoodError(f"unknown --kind '{cfg.kind}': choose one of {', '.join(BUILDERS)}")
    if cfg.epochs < 1 or cfg.batch_size < 1:
        raise MoodError("--epochs and --batch-size must be at least 1")
    if (cfg.kind == "flow") != (cfg.flow is not None):
        raise MoodError("--kind flow needs --flow FLOW.pt from `mood fit-flow`; --kind mlp and mopo take none")
    if cfg.target is not None and cfg.target not in MLP_TARGETS:
        raise MoodError(f"unknown --target '{cfg.target}' of --kind mlp: choose one of {', '.join(MLP_TARGETS)}")
    if cfg.termination not in TERMINATION_MODES or cfg.termination_epochs < 1:
        raise MoodError(f"--termination must be one of {', '.join(TERMINATION_MODES)} and --termination-epochs "
                        f"at least 1, got {cfg.termination!r} and {cfg.termination_epochs}")
    check_applicable(cfg)
    box_margin(cfg)
    if cfg.activation not in ACTIVATIONS:
        raise MoodError(f"unknown --activation '{cfg.activation}': choose one of {', '.join(ACTIVATIONS)}")


def run_fit_mapper(cfg: FitMapperConfig) -> FitMapperResult:
    _check(cfg)
    out = check_output_path(cfg.output, [p for p in (cfg.data, cfg.flow) if p])
    device = resolve_device(cfg.device)
    data = load_dataset(cfg.data)
    test = load_dataset(cfg.test) if cfg.test else None
    if test is not None and (test.obs_dim, test.act_dim) != (data.obs_dim, data.act_dim):
        raise MoodError(f"--test {cfg.test} has {test.obs_dim}/{test.act_dim} state/action dimensions but "
                        f"{cfg.data} has {data.obs_dim}/{data.act_dim}: use a split of the same env")
    torch.manual_seed(cfg.seed)
    run = StageRun(out, asdict(cfg), cfg.resume, cfg.quiet)
    world, extra = BUILDERS[cfg.kind](cfg, data, device, run)
    world.eval()
    clf, term = termination_rule(world.facts, data.next_observations, data.terminals, cfg.termination,
                                 cfg.termination_epochs, cfg.seed, device, run.log)
    world.rule_changed()
    margin = box_margin(cfg)
    if margin is not None:
        world.box = StateBox.from_data(data.next_observations, margin).to(device)
    errors = {"train": one_step_errors(world, data, cfg.error_rows, device)}
    if test is not None:
        errors["test"] = one_step_errors(world, test, cfg.error_rows, device)
    inputs = {k: v for k, v in (("data", cfg.data), ("flow", cfg.flow), ("test", cfg.test)) if v}
    prov = provenance("fit-mapper", asdict(cfg), inputs)
    ckpt = {
        **world.to_checkpoint(),
        "start_states": torch.as_tensor(data.episode_starts()),
        "logp_threshold": None,
        "one_step_errors": errors,
        "data_sha256": prov["inputs"]["data"]["sha256"],
        "termination_model": clf,
        "state_box": None if world.box is None else world.box.to_checkpoint(),
        **extra,
        "provenance": prov,
    }
    save_checkpoint(out, "world", ckpt)
    for line in format_errors(errors):
        run.log(line)
    res = FitMapperResult(out, errors, ckpt["logp_threshold"], cfg.kind, extra.get("fit_summary", {}), term)
    run.finish(res)
    return res


def _tensors(data: TransitionData, device: torch.device) -> tuple[torch.Tensor, ...]:
    return tuple(torch.as_tensor(getattr(data, k), device=device)
                 for k in ("observations", "actions", "next_observations", "rewards"))


def build_flow_world(cfg: FitMapperConfig, data: TransitionData, device: torch.device,
                     run: StageRun) -> tuple[WorldModel, dict[str, Any]]:
    """MOOD-CRL / MOOD-RL: train G between F(x~) and F(x) (the flow stays fixed)."""
    blob = load_checkpoint(cfg.flow, "flow")
    if blob["data_sha256"] != sha256_file(cfg.data):
        raise MoodError(f"{cfg.flow} was fitted on another data set than {cfg.data}: fit the mapper on the "
                        "flow's own data (or refit the flow on this one)")
    facts = world_facts(data, cfg, blob.get("env_id"))
    flow = TupleFlow.from_checkpoint(blob).to(device).eval()
    for p in flow.parameters():
        p.requires_grad_(False)
    n, m = data.obs_dim, data.act_dim
    D = 2 * n + m + 1
    outputs = list(range(n + m, D)) if flow.adjacency is not None else list(range(D))
    x = torch.as_tensor(data.tuples(), device=device)
    U = batched(flow.encode, x)
    U_tilde = batched(flow.encode, perturbed(x[:, :n], x[:, n:n + m]))
    mapper = Mapper(D, outputs, cfg.hidden, cfg.activation).to(device)
    run.open()
    run.log(f"{len(x)} tuples; mapper predicts {len(outputs)} of {D} base coordinates")
    out_idx = torch.as_tensor(outputs, device=device)

    def loss_fn(rows: torch.Tensor) -> torch.Tensor:
        return (mapper.net(U_tilde[rows]) - U[rows][:, out_idx]).abs().sum(1).mean()

    _fit_with_progress(cfg, run, "L1 in base space", loss_fn, mapper, len(x), device)
    quantiles = blob["logp_quantiles"]
    key = str(cfg.logp_quantile)
    if key in quantiles:
        threshold = float(quantiles[key])
    else:
        threshold = torch.quantile(batched(flow.log_prob, x[:1_000_000]).double(), cfg.logp_quantile).item()
    world = FlowWorld(facts, flow, mapper)
    extra = {"logp_threshold": threshold, "logp_thresholds": {"tuple": threshold}, "logp_quantile": cfg.logp_quantile,
             "logp_quantiles": quantiles, "graph": blob.get("graph"), "order": blob.get("order")}
    if world.separable:  # the factors of log p exist: calibrate the transition score and each factor's cut
        factors = batched(lambda rows: factor_sums(flow.log_prob_parts(rows), n, m), x[:1_000_000]).double()
        extra["logp_thresholds"]["transition"] = torch.quantile(factors[:, 2], cfg.logp_quantile).item()
        extra["factor_thresholds"] = dict(zip(FACTORS, torch.quantile(factors, FACTOR_QUANTILE, dim=0).tolist(),
                                              strict=True))
        run.log("thresholds c: " + ", ".join(f"{k} {v:.3f}" for k, v in extra["logp_thresholds"].items()))
    return world, extra


def build_mlp_world(cfg: FitMapperConfig, data: TransitionData, device: torch.device,
                    run: StageRun) -> tuple[WorldModel, dict[str, Any]]:
    """The MLP baseline: L1 on standardised (s' - s, r) (``delta``) or (s', r) (``next``)."""
    facts = world_facts(data, cfg)
    s, a, s2, r = _tensors(data, device)
    target = cfg.target or "delta"
    inputs, targets = torch.cat([s, a], dim=1), mlp_targets(s, s2, r, target)
    world = MLPWorld(facts, cfg.hidden, cfg.activation, MLPWorld.io_statistics(inputs, targets),
                     target=target).to(device)
    y = (targets - world.out_mean) / world.out_std
    what = "(s' - s, r)" if target == "delta" else "(s', r)"
    run.open()
    run.log(f"{len(s)} transitions; MLP {list(cfg.hidden)} predicts {what}")

    def loss_fn(rows: torch.Tensor) -> torch.Tensor:
        return (world.standardized_output(s[rows], a[rows]) - y[rows]).abs().sum(1).mean()

    _fit_with_progress(cfg, run, "L1 standardised", loss_fn, world.net, len(s), device)
    return world, {}


def build_mopo_world(cfg: FitMapperConfig, data: TransitionData, device: torch.device,
                     run: StageRun) -> tuple[WorldModel, dict[str, Any]]:
    """MOPO: Gaussian ensemble with holdout early stopping; ``--epochs`` is the maximum."""
    if cfg.mopo_arch not in ARCHITECTURES:
        raise MoodError(f"unknown --mopo-arch '{cfg.mopo_arch}': choose one of {', '.join(ARCHITECTURES)}")
    facts = world_facts(data, cfg)
    s, a, s2, r = _tensors(data, device)
    world = MopoWorld(facts, cfg.mopo_arch, cfg.mopo_penalty).to(device)
    run.open()
    run.log(f"{len(s)} transitions; MOPO ensemble '{cfg.mopo_arch}', penalty {cfg.mopo_penalty}")

    def on_epoch(epoch: int, loss: float, mse: list[float]) -> None:
        run.metric({"epoch": epoch, "nll": loss, "holdout_mse_mean": sum(mse) / len(mse),
                    "holdout_mse_min": min(mse)})
        bar.advance(1, f"NLL {loss:8.4f} holdout MSE {sum(mse) / len(mse):8.5f}")

    with run.progress("fit-mapper mopo", cfg.epochs) as bar:
        summary = fit_ensemble(world, s, a, s2, r, cfg.epochs, cfg.batch_size, cfg.lr, cfg.weight_decay,
                               cfg.seed, on_epoch, checkpoint=run.fit_checkpoint(), every=cfg.checkpoint_every,
                               restore=run.fit_state)
    run.log(f"ensemble stopped after {summary['epochs']} epochs; holdout MSE {summary['holdout_mse']}; "
            f"elites {summary['elites']}")
    return world, {"fit_summary": summary}


def _fit_with_progress(cfg: FitMapperConfig, run: StageRun, label: str,
                       loss_fn: Callable[[torch.Tensor], torch.Tensor], module: torch.nn.Module, n_rows: int,
                       device: torch.device) -> None:
    """The shared fit loop of G and the MLP, with metrics, progress and resume checkpoints."""
    if run.state is not None:
        module.load_state_dict(run.state["model"])

    def on_epoch(epoch: int, loss: float) -> None:
        run.metric({"epoch": epoch, "loss": loss})
        bar.advance(1, f"{label} {loss:9.4f}")

    checkpoint = run.fit_checkpoint(lambda: {"model": module.state_dict()})
    with run.progress(f"fit-mapper {cfg.kind}", cfg.epochs) as bar:
        fit(loss_fn, module.parameters(), n_rows, cfg.epochs, cfg.batch_size, cfg.lr, cfg.weight_decay, cfg.seed,
            on_epoch, device, checkpoint, cfg.checkpoint_every, run.fit_state)


BUILDERS: dict[str, Callable[..., tuple[WorldModel, dict[str, Any]]]] = {
    "flow": build_flow_world, "mlp": build_mlp_world, "mopo": build_mopo_world,
}
