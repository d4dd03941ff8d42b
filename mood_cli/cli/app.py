"""The ``mood`` command line, generated from the stage configs (:mod:`mood_cli.stages.configs`).

Each command's options are its config's fields (:func:`~mood_cli.cli.options.config_command`); the
command imports its stage inside the function (so ``mood --help`` imports no torch), runs it and
prints the summary. A :class:`MoodError` becomes one line on stderr and exit code 2 (bad input)
through :func:`~mood_cli.core.errors.guarded`, with no traceback and no output file.
"""

from __future__ import annotations

import sys
from typing import Annotated, Any

import typer

from mood_cli.cli.graph import graph_app
from mood_cli.cli.options import config_command
from mood_cli.core.errors import MoodError
from mood_cli.core.runs import console
from mood_cli.stages.configs import (
    CollectConfig,
    CounterfactualConfig,
    EvalModelConfig,
    EvaluateConfig,
    FitFlowConfig,
    FitMapperConfig,
    GridCounterfactualConfig,
    GridErrorsConfig,
    ReportConfig,
    SplitConfig,
    TrainPolicyConfig,
)

__all__ = ["app", "main"]

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="MOOD-CRL: model-based offline RL with causal normalizing flows, in stages.")
app.add_typer(graph_app, name="graph")


@app.callback(invoke_without_command=True)
def _main(ctx: typer.Context,
          threads: Annotated[int, typer.Option(help="Torch CPU threads (0 = torch's default). Give "
                                                    "each of several parallel stages 1.")] = 0,
          version: Annotated[bool, typer.Option("--version", help="Print mood's version and exit (with -v, the "
                                                                  "versions record every artifact's provenance "
                                                                  "holds).")] = False,
          verbose: Annotated[bool, typer.Option("--verbose", "-v", help="With --version: the versions record "
                                                                        "too.")] = False) -> None:
    if version:
        from mood_cli import __version__

        typer.echo(f"mood {__version__}")
        if verbose:
            if threads > 0:
                import torch
                torch.set_num_threads(threads)
            from mood_cli.core.artifacts import versions

            for key, value in versions().items():
                typer.echo(f"{key}: {value}")
        raise typer.Exit()
    if ctx.invoked_subcommand is None:
        typer.echo(ctx.get_help())
        raise typer.Exit()
    if threads > 0:
        import torch
        torch.set_num_threads(threads)


def _echo_table(markdown: str, *paths: object) -> None:
    """Print a stage's table and the files it wrote."""
    typer.echo(markdown)
    typer.echo(f"wrote {', '.join(map(str, paths[:-1]))} and {paths[-1]}")


def _graph_or_no_graph(cfg: FitFlowConfig) -> None:
    if cfg.graph is None and not cfg.no_graph:
        raise MoodError("give --graph GRAPH.yaml (MOOD-CRL) or --no-graph (MOOD-RL), not both or neither")


@config_command(app, "collect", CollectConfig, run="mood_cli.stages.collect:run_collect")
def collect(cfg: CollectConfig, res: Any) -> None:
    """Record every transition of a REINFORCE agent learning online in the real env (HDF5)."""
    console.print(f"wrote {res.output}: {res.transitions} transitions, {res.episodes} episodes; mean return "
                  f"first 100 {res.mean_return_first:z.1f}, last 100 {res.mean_return_last:z.1f} "
                  f"({res.steps_per_second:.0f} steps/s)")


@config_command(app, "split", SplitConfig, run="mood_cli.stages.split:run_split")
def split(cfg: SplitConfig, res: Any) -> None:
    """Select an episode range (or a state range) of a data set, deterministically from the seed."""
    console.print(f"wrote {res.output}: {res.transitions} transitions from {res.episodes} episodes; "
                  f"top-10% episode return {res.top10_return:z.1f}")


@config_command(app, "fit-flow", FitFlowConfig, run="mood_cli.stages.fit_flow:run_fit_flow", check=_graph_or_no_graph)
def fit_flow(cfg: FitFlowConfig, res: Any) -> None:
    """Fit the causal normalizing flow F to the (s, a, s', r) tuples of a data set."""
    console.print(f"wrote {res.output}: log-likelihood per tuple train {res.train_loglik:.3f}, held-out "
                  f"{res.holdout_loglik:.3f}; inverse passes per layer {res.passes}")


@config_command(app, "fit-mapper", FitMapperConfig, run="mood_cli.stages.fit_mapper:run_fit_mapper")
def fit_mapper(cfg: FitMapperConfig, res: Any) -> None:
    """Fit a world model (the flow's base-space mapper G, or the MLP / MOPO baseline) and write it."""
    from mood_cli.stages.fit_mapper import format_errors

    for line in format_errors(res.errors):
        console.print(line)
    term = res.termination
    scores = (f": held-out precision {term['precision']:.3f}, recall {term['recall']:.3f}"
              if term.get("source") == "learned" else "")
    console.print(f"termination: {term.get('source')}{scores}")
    c = "none (no truncation)" if res.logp_threshold is None else f"{res.logp_threshold:.3f}"
    console.print(f"wrote {res.output}: {res.kind} world, default log-likelihood threshold c = {c}")


@config_command(app, "train-policy", TrainPolicyConfig, run="mood_cli.stages.train_seeds:run_train_seeds")
def train_policy(cfg: TrainPolicyConfig, results: Any) -> None:
    """Train a policy inside a world model, online in the real env, or with OptiDICE from the data.

    With --seeds, one policy per seed in one process (in a world model, the seeds' episodes share each
    batched model step).
    """
    if results and results[0].world_step:
        console.print(f"world step: {results[0].world_step}")
    for res in results:
        console.print(f"wrote {res.output}: {res.method} final real return {res.final_return:z.1f} (mean of the "
                      f"last 3 evaluations; the last {res.last_return:z.1f} +- {res.final_real_se:z.1f}, "
                      f"best {res.best_real_return:z.1f})")


@config_command(app, "evaluate", EvaluateConfig, run="mood_cli.stages.evaluate:run_evaluate")
def evaluate(cfg: EvaluateConfig, out: Any) -> None:
    """Run a policy in the real env over seeded episodes; print mean and standard error.

    On Hopper, Walker2d and HalfCheetah the D4RL-normalised score is printed too (and written to --json).
    """
    res, score = out.eval, out.d4rl
    normalised = f"; D4RL-normalised score {score[0]:z.1f} +- {score[1]:z.1f}" if score else ""
    typer.echo(f"{out.env_id}: return {res.mean:z.1f} +- {res.se:z.1f} (standard error, {len(res.returns)} "
               f"episodes){normalised}")


@config_command(app, "report", ReportConfig, run="mood_cli.stages.report:run_any_report")
def report(cfg: ReportConfig, res: Any) -> None:
    """Aggregate runs into a results table (Markdown, CSV) and learning curves (PNG)."""
    paths = [res.table_path, res.csv_path, *([f"{res.runs_path} (one row per run)"] if res.runs_path else []),
             res.plot_path]
    _echo_table(res.table_markdown, *paths)


@config_command(app, "eval-model", EvalModelConfig, run="mood_cli.stages.eval_model:run_eval_model")
def eval_model(cfg: EvalModelConfig, res: Any) -> None:
    """One-step and open-loop H-step errors of world models on the training split and another split."""
    for note in res.notes:
        console.print(note)
    _echo_table(res.table_markdown, res.table_path, res.csv_path, res.plot_path)


@config_command(app, "grid-errors", GridErrorsConfig, run="mood_cli.stages.grid_errors:run_grid_errors")
def grid_errors(cfg: GridErrorsConfig, res: Any) -> None:
    """The paper's grid experiment: L1 next-cell error per state and action (heatmaps, seen/unseen means)."""
    _echo_table(res.table_markdown, res.table_path, res.csv_path, res.pairs_csv_path, res.plot_path)


@config_command(app, "counterfactual", CounterfactualConfig, run="mood_cli.stages.counterfactual:run_counterfactual")
def counterfactual(cfg: CounterfactualConfig, res: Any) -> None:
    """What if: the counterfactual (or interventional) s' and r of each factual row under an intervention."""
    sm = res.summary
    line = f"wrote {cfg.output}: {sm['query']} answers for {sm['rows']} rows ({sm['world_kind']} world)"
    if "in_support" in sm:
        line += f"; {sm['in_support']} in support (log p(s*, a*) >= {sm['support_threshold']:.3f})"
    typer.echo(line)
    if "restore" in sm:
        rs = sm["restore"]
        typer.echo(f"simulator: {rs['restored']} rows restored to {rs['tolerance']:g}, {rs['failed']} left out "
                   f"({rs['clipped_velocity']} with a clipped velocity)")
        for split_name, e in sm["errors"].items():
            typer.echo(f"{split_name:15s} rows {e['rows']:6d}   s' MAE {e['s_next_mae']:.5f}   "
                       f"r MAE {e['reward_mae']:.5f}")


@config_command(app, "grid-counterfactual", GridCounterfactualConfig,
                run="mood_cli.stages.grid_counterfactual:run_grid_counterfactual")
def grid_counterfactual(cfg: GridCounterfactualConfig, res: Any) -> None:
    """The grid: the counterfactual of every (cell, move) pair against the env's own step, as heatmaps."""
    _echo_table(res.table_markdown, res.table_path, res.csv_path, res.plot_path)


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        console.print("interrupted")
        sys.exit(130)
