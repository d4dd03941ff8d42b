"""The ``mood`` command line: thin wrappers that parse options into a stage config and call it.

Every stage is a pure function in :mod:`mood_cli.stages`; a :class:`MoodError` becomes one
line on stderr and exit code 2 (bad input) through :func:`~mood_cli.core.errors.guarded`, with no
traceback and no output file.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from mood_cli.cli.graph import graph_app
from mood_cli.core.errors import MoodError, guarded
from mood_cli.core.runs import console

__all__ = ["app", "main"]

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="MOOD-CRL: model-based offline RL with causal normalizing flows, in stages.")
app.add_typer(graph_app, name="graph")

T = TypeVar("T")

Seed = Annotated[int, typer.Option(help="Random seed; the same seed gives the same result on CPU.")]
Device = Annotated[str, typer.Option(help="cpu, cuda or auto.")]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bar.")]
Resume = Annotated[bool, typer.Option("--resume", help="Continue a killed run from its run folder's resume.pt "
                                                       "(same options); starts fresh when there is none.")]
Output = Annotated[Path, typer.Option("-o", "--output", help="Output file.")]
Lr = Annotated[float, typer.Option(help="Adam learning rate (paper: 1e-4).")]
WeightDecay = Annotated[float, typer.Option(help="L2 weight regularisation.")]
BatchSize = Annotated[int, typer.Option(help="Minibatch size.")]
CheckpointEvery = Annotated[int, typer.Option(help="Write resume.pt every N epochs (0: never).")]


def _hidden(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(t) for t in text.split(","))
    except ValueError:
        raise MoodError(f"layer sizes '{text}' must be comma-separated integers, e.g. 64,64,64") from None
    if not sizes or min(sizes) < 1:
        raise MoodError(f"layer sizes '{text}' must be positive")
    return sizes


@app.callback()
def _main(threads: Annotated[int, typer.Option(help="Torch CPU threads (0 = torch's default). Give "
                                                    "each of several parallel stages 1.")] = 0) -> None:
    if threads > 0:
        import torch
        torch.set_num_threads(threads)


@app.command()
def collect(
    env: Annotated[str, typer.Option(help="Gymnasium MuJoCo env id, e.g. InvertedPendulum-v5.")],
    episodes: Annotated[int, typer.Option(help="Episodes the online REINFORCE collector plays.")] = 3000,
    output: Output = Path("data.h5"),
    seed: Seed = 0,
    lr: Annotated[float, typer.Option(help="Collector learning rate (sets how fast data quality rises).")] = 3e-4,
    batch_episodes: Annotated[int, typer.Option(help="Episodes played side by side per update.")] = 16,
    episodes_per_update: Annotated[int, typer.Option(help="Episodes per policy update.")] = 16,
    exhaustive: Annotated[bool, typer.Option("--exhaustive", help="mood/Grid15x15-v0 only: every (free cell, "
                                                                  "move) pair once, no agent.")] = False,
    quiet: Quiet = False,
) -> None:
    """Record every transition of a REINFORCE agent learning online in the real env (HDF5)."""
    from mood_cli.stages.collect import CollectConfig, run_collect
    res = guarded(lambda: run_collect(CollectConfig(env, episodes, str(output), seed, lr, batch_episodes=batch_episodes,
                                                 episodes_per_update=episodes_per_update, quiet=quiet,
                                                 exhaustive=exhaustive)))
    console.print(f"wrote {res.output}: {res.transitions} transitions, {res.episodes} episodes; mean return "
                  f"first 100 {res.mean_return_first:z.1f}, last 100 {res.mean_return_last:z.1f} "
                  f"({res.steps_per_second:.0f} steps/s)")


@app.command()
def split(
    data: Annotated[Path, typer.Argument(help="Data set: an HDF5 file from `mood collect` or D4RL, "
                                              "or a Minari data set folder.")],
    output: Output,
    quality: Annotated[str | None, typer.Option(help="low: episodes [0, 2000); medium: [2000, 3000) "
                                                     "subsampled to the size of low.")] = None,
    episodes: Annotated[str | None, typer.Option(help="Any episode range START:STOP.")] = None,
    states: Annotated[str | None, typer.Option(help="State-index range START:STOP (the grid's cell), "
                                                    "e.g. 45:225.")] = None,
    max_rows: Annotated[int | None, typer.Option(help="Subsample to at most this many transitions.")] = None,
    seed: Seed = 0,
) -> None:
    """Select an episode range (or a state range) of a data set, deterministically from the seed."""
    from mood_cli.stages.split import SplitConfig, run_split
    res = guarded(lambda: run_split(SplitConfig(str(data), str(output), quality, episodes, max_rows, seed,
                                             states=states)))
    console.print(f"wrote {res.output}: {res.transitions} transitions from {res.episodes} episodes; "
                  f"top-10% episode return {res.top10_return:z.1f}")


@app.command("fit-flow")
def fit_flow(
    data: Annotated[Path, typer.Argument(help="Training data set: an HDF5 file or a Minari data set folder.")],
    output: Output = Path("flow.pt"),
    graph: Annotated[Path | None, typer.Option(help="Causal graph YAML (graphs/*.yaml).")] = None,
    no_graph: Annotated[bool, typer.Option("--no-graph", help="Fit a plain MAF without the causal mask "
                                                               "(the MOOD-RL baseline).")] = False,
    target: Annotated[str, typer.Option(help="What the flow models of the next state: delta (s' - s, sheared "
                                             "inside the flow; log p unchanged) or next (s').")] = "delta",
    order: Annotated[str | None, typer.Option(help="With --no-graph: complete (the complete time-ordered DAG, "
                                                   "default) or alternating (unmasked, layers alternate the "
                                                   "variable order; an ablation).")] = None,
    epochs: Annotated[int, typer.Option(help="Passes over the data (paper: 2000).")] = 2000,
    transforms: Annotated[int, typer.Option(help="Autoregressive transforms (paper: 5).")] = 5,
    hidden: Annotated[str, typer.Option(help="Conditioner layer sizes (paper: 64,64,64).")] = "64,64,64",
    lr: Lr = 1e-4,
    weight_decay: WeightDecay = 1e-5,
    batch_size: BatchSize = 1024,
    noise: Annotated[float, typer.Option(help="Std of the Gaussian noise added to standardised tuples.")] = 0.05,
    holdout: Annotated[float, typer.Option(help="Fraction of tuples held out for the log-likelihood.")] = 0.1,
    checkpoint_every: CheckpointEvery = 50,
    seed: Seed = 0,
    device: Device = "cpu",
    quiet: Quiet = False,
    resume: Resume = False,
) -> None:
    """Fit the causal normalizing flow F to the (s, a, s', r) tuples of a data set."""
    from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow

    def go() -> Any:
        if (graph is not None) == no_graph:
            raise MoodError("give --graph GRAPH.yaml (MOOD-CRL) or --no-graph (MOOD-RL), not both or neither")
        return run_fit_flow(FitFlowConfig(str(data), str(output), str(graph) if graph else None, epochs,
                                          transforms, _hidden(hidden), "elu", lr, weight_decay, batch_size,
                                          noise, holdout, seed, device, quiet, checkpoint_every=checkpoint_every,
                                          resume=resume, target=target, order=order))
    res = guarded(go)
    console.print(f"wrote {res.output}: log-likelihood per tuple train {res.train_loglik:.3f}, held-out "
                  f"{res.holdout_loglik:.3f}; inverse passes per layer {res.passes}")


@app.command("fit-mapper")
def fit_mapper(
    data: Annotated[Path, typer.Argument(help="Training data set (--kind flow: the flow's own).")],
    flow: Annotated[Path | None, typer.Option(help="Flow checkpoint from `mood fit-flow` (--kind flow).")] = None,
    kind: Annotated[str, typer.Option(help="flow (MOOD-CRL / MOOD-RL), mlp or mopo.")] = "flow",
    output: Output = Path("world.pt"),
    test: Annotated[Path | None, typer.Option(help="A second data set to report one-step errors on.")] = None,
    epochs: Annotated[int, typer.Option(help="Passes over the data (paper: 1000; mopo: the maximum).")] = 1000,
    hidden: Annotated[str, typer.Option(help="Layer sizes of G or the MLP.")] = "512,512,512,512",
    lr: Lr = 1e-4,
    weight_decay: WeightDecay = 1e-5,
    batch_size: BatchSize = 1024,
    logp_quantile: Annotated[float, typer.Option(help="Default truncation threshold c: this quantile of "
                                                      "the training tuples' log-likelihood.")] = 0.01,
    mopo_arch: Annotated[str, typer.Option(help="MOPO ensemble: published (7 x 4x200 swish, 5 elites) or paper "
                                                "(1 x 4x512 ELU).")] = "published",
    mopo_penalty: Annotated[float, typer.Option(help="MOPO reward penalty lambda.")] = 1.0,
    target: Annotated[str | None, typer.Option(help="--kind mlp: regress delta (s' - s, default) or next (s' "
                                                    "itself, the paper's MLP).")] = None,
    checkpoint_every: CheckpointEvery = 50,
    seed: Seed = 0,
    device: Device = "cpu",
    quiet: Quiet = False,
    resume: Resume = False,
) -> None:
    """Fit a world model (the flow's base-space mapper G, or the MLP / MOPO baseline) and write it."""
    from mood_cli.stages.fit_mapper import FitMapperConfig, format_errors, run_fit_mapper
    res = guarded(lambda: run_fit_mapper(FitMapperConfig(
        str(data), str(output), str(flow) if flow else None, kind, str(test) if test else None, epochs,
        _hidden(hidden), "leaky_relu", lr, weight_decay, batch_size, logp_quantile, mopo_arch, mopo_penalty,
        seed=seed, device=device, quiet=quiet, checkpoint_every=checkpoint_every, resume=resume, target=target)))
    for line in format_errors(res.errors):
        console.print(line)
    c = "none (no truncation)" if res.logp_threshold is None else f"{res.logp_threshold:.3f}"
    console.print(f"wrote {res.output}: {res.kind} world, default log-likelihood threshold c = {c}")


@app.command("train-policy")
def train_policy(
    output: Output = Path("policy.pt"),
    world: Annotated[Path | None, typer.Option(help="World checkpoint (offline training in the model).")] = None,
    env: Annotated[str | None, typer.Option(help="Train online in this real env instead (Online).")] = None,
    data: Annotated[Path | None, typer.Option(help="Data set for --algo optidice (model-free, offline).")] = None,
    algo: Annotated[str, typer.Option(help="reinforce, ppo or optidice.")] = "reinforce",
    episodes: Annotated[int, typer.Option(help="Training episodes (paper: REINFORCE 5000, PPO 3000).")] = 5000,
    seed: Seed = 0,
    lr: Annotated[float | None, typer.Option(help="Policy learning rate (default: the algorithm's).")] = None,
    batch_episodes: Annotated[int | None, typer.Option(help="Episodes per rollout batch (default: the "
                                                            "algorithm's: REINFORCE 50, PPO 10).")] = None,
    eval_every: Annotated[int, typer.Option(help="Evaluate in the real env every N episodes.")] = 100,
    eval_episodes: Annotated[int, typer.Option(help="Real-env episodes per evaluation.")] = 10,
    logp_threshold: Annotated[float | None, typer.Option(help="Truncate a model episode when log p < c "
                                                              "(default: the world's stored c).")] = None,
    max_steps: Annotated[int | None, typer.Option(help="Model episode time limit (default: the env's).")] = None,
    alpha: Annotated[float | None, typer.Option(help="OptiDICE's divergence weight (default 0.1).")] = None,
    setting: Annotated[str | None, typer.Option(help="A label recorded in config.yaml for `mood report --grid`, "
                                                     "e.g. ppo-low, online-ppo, optidice-low.")] = None,
    ood_cut: Annotated[str | None, typer.Option(help="In a model, a step with log p < c: terminal (default, the "
                                                     "paper: ends the episode, no reward, no bootstrap) or "
                                                     "bootstrap (keeps its reward; PPO bootstraps).")] = None,
    ood_score: Annotated[str | None, typer.Option(help="Score compared with c: tuple (default: log p(s, a, s', r)) "
                                                       "or transition (log p(s', r | s, a)).")] = None,
    ood_bootstrap: Annotated[bool | None, typer.Option(
        "--ood-bootstrap/--ood-terminal", help="Deprecated: --ood-cut bootstrap / --ood-cut terminal.")] = None,
    device: Device = "cpu",
    quiet: Quiet = False,
    resume: Resume = False,
) -> None:
    """Train a policy inside a world model, online in the real env, or with OptiDICE from the data."""
    from mood_cli.stages.train_policy import TrainPolicyConfig, run_train_policy

    def go() -> Any:
        cut = ood_cut
        if ood_bootstrap is not None:
            alias = "bootstrap" if ood_bootstrap else "terminal"
            if cut is not None and cut != alias:
                raise MoodError(f"--ood-{alias} (deprecated) contradicts --ood-cut {cut}: give --ood-cut alone")
            cut = alias
        return run_train_policy(TrainPolicyConfig(
            str(output), str(world) if world else None, env, str(data) if data else None, algo, episodes, seed, lr,
            batch_episodes, eval_every, eval_episodes, logp_threshold, max_steps, alpha, device, quiet, resume,
            setting, ood_cut=cut, ood_score=ood_score))
    res = guarded(go)
    console.print(f"wrote {res.output}: {res.method} final real return {res.final_real_return:z.1f} "
                  f"+- {res.final_real_se:z.1f} (best {res.best_real_return:z.1f})")


@app.command()
def evaluate(
    policy: Annotated[Path | None, typer.Argument(help="Policy checkpoint from `mood train-policy`.")] = None,
    env: Annotated[str | None, typer.Option(help="Env id (default: the policy's own).")] = None,
    episodes: Annotated[int, typer.Option(help="Seeded evaluation episodes.")] = 20,
    seed: Seed = 0,
    random: Annotated[bool, typer.Option("--random", help="Evaluate a uniform random policy.")] = False,
    stochastic: Annotated[bool, typer.Option("--stochastic", help="Sample actions instead of the mean.")] = False,
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write the result as JSON.")] = None,
) -> None:
    """Run a policy in the real env over seeded episodes; print mean and standard error.

    On Hopper, Walker2d and HalfCheetah the D4RL-normalised score is printed too (and written to --json).
    """
    from mood_cli.stages.evaluate import EvaluateConfig, run_evaluate
    out = guarded(lambda: run_evaluate(EvaluateConfig(str(policy) if policy else None, env, episodes, seed,
                                                   random, stochastic, str(json_out) if json_out else None)))
    res, score = out.eval, out.d4rl
    normalised = f"; D4RL-normalised score {score[0]:z.1f} +- {score[1]:z.1f}" if score else ""
    typer.echo(f"{out.env_id}: return {res.mean:z.1f} +- {res.se:z.1f} (standard error, {len(res.returns)} "
               f"episodes){normalised}")


@app.command()
def report(
    runs: Annotated[list[Path] | None, typer.Argument(help="Run folders of `mood train-policy`.")] = None,
    output: Annotated[Path, typer.Option("-o", "--output", help="Report folder.")] = Path("report"),
    data: Annotated[Path | None, typer.Option(help="Training data set, for the top-10% line.")] = None,
    random_episodes: Annotated[int, typer.Option(help="Episodes for the random-policy row (0: skip).")] = 20,
    grid: Annotated[Path | None, typer.Option(help="Instead of RUNS: an experiment folder of "
                                                   "examples/Makefile (or its archive of logs, `make archive`); "
                                                   "draws the paper's figure and table, and lists every counted "
                                                   "run in runs.csv.")] = None,
) -> None:
    """Aggregate runs into a results table (Markdown, CSV) and learning curves (PNG)."""
    from mood_cli.stages.report import ReportConfig, run_grid_report, run_report
    if grid is not None:
        res = guarded(lambda: run_grid_report(str(grid), str(output)))
    else:
        res = guarded(lambda: run_report(ReportConfig([str(r) for r in runs or []], str(output),
                                                   str(data) if data else None, random_episodes)))
    typer.echo(res.table_markdown)
    per_run = f", {res.runs_path} (one row per run)" if res.runs_path else ""
    typer.echo(f"wrote {res.table_path}, {res.csv_path}{per_run} and {res.plot_path}")


@app.command("eval-model")
def eval_model(
    worlds: Annotated[list[str], typer.Argument(help="World checkpoints of `mood fit-mapper` (any kind), as PATH "
                                                    "or LABEL=PATH.")],
    data: Annotated[Path, typer.Option(help="The worlds' training split.")],
    other: Annotated[Path, typer.Option(help="The other split (out of distribution for the worlds).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")] = Path("eval-model"),
    horizons: Annotated[str, typer.Option(help="Open-loop horizons H, comma-separated.")] = "1,5,10,25,50",
    starts: Annotated[int, typer.Option(help="Start rows K per split and horizon.")] = 500,
    rows: Annotated[int, typer.Option(help="Rows for the one-step MAE.")] = 20_000,
    seed: Seed = 0,
    json_out: Annotated[Path | None, typer.Option("--json", help="Also write the results as JSON.")] = None,
    device: Device = "cpu",
) -> None:
    """One-step and open-loop H-step errors of world models on the training split and another split."""
    from mood_cli.stages.eval_model import EvalModelConfig, run_eval_model
    res = guarded(lambda: run_eval_model(EvalModelConfig(
        worlds=list(worlds), data=str(data), other=str(other), output=str(output), horizons=_hidden(horizons),
        starts=starts, rows=rows, seed=seed, json=str(json_out) if json_out else None, device=device)))
    typer.echo(res.table_markdown)
    typer.echo(f"wrote {res.table_path}, {res.csv_path} and {res.plot_path}")


@app.command("grid-errors")
def grid_errors(
    world: Annotated[list[str], typer.Option(help="LABEL=WORLD.pt of `mood fit-mapper` (any --kind); repeat it, "
                                                  "e.g. --world CNF=world.pt --world MLP=mlp.pt.")],
    data: Annotated[Path, typer.Option(help="The grid's exhaustive data set (`mood collect --exhaustive`).")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Output folder.")] = Path("grid-errors"),
    baseline: Annotated[str | None, typer.Option(help="Label the ratio divides by (default: the last "
                                                      "--world).")] = None,
) -> None:
    """The paper's grid experiment: L1 next-cell error per state and action (heatmaps, seen/unseen means)."""
    from mood_cli.stages.grid_errors import GridErrorsConfig, parse_world_spec, run_grid_errors
    res = guarded(lambda: run_grid_errors(GridErrorsConfig([parse_world_spec(w) for w in world], str(data),
                                                        str(output), baseline)))
    typer.echo(res.table_markdown)
    typer.echo(f"wrote {res.table_path}, {res.csv_path}, {res.pairs_csv_path} and {res.plot_path}")


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        console.print("interrupted")
        sys.exit(130)
