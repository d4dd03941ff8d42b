"""``mood graph``: check, draw and derive causal graphs (thin wrappers over :mod:`mood_cli.graphs`).

Bad input becomes one ``error:`` line and exit code 2 through :func:`~mood_cli.core.errors.guarded`; the
heavy imports (torch, gymnasium, matplotlib) happen inside the commands so ``mood --help``
stays fast.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, TypeVar

import typer

from mood_cli.core.errors import MoodError, guarded
from mood_cli.core.runs import console

__all__ = ["graph_app"]

T = TypeVar("T")

graph_app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                        help="Check, draw and derive causal graphs over (s, a, s', r).")

GraphArg = Annotated[Path, typer.Argument(help="Causal graph YAML (graphs/*.yaml or your own).")]
EnvModule = Annotated[str | None, typer.Option(help="Import this module first (it registers your env with "
                                                    "gymnasium); the same as --env MODULE:EnvId.")]
EnvSpec = Annotated[Path | None, typer.Option(help="Env spec YAML: the variable names (and termination, time "
                                                   "limit) of an env mood does not know.")]


def _env(env: str | None, env_module: str | None) -> str | None:
    """``--env`` (with ``--env-module``); ``--env-module`` alone imports the module the graph's env needs."""
    from mood_cli.envs.real import canonical_env_id, import_named_module

    if env_module and not env:
        import_named_module(env_module)
        return None
    return canonical_env_id(env, env_module) if env else None


@graph_app.command("check")
def check(
    graph: GraphArg,
    env: Annotated[str | None, typer.Option(help="Env id to check against (default: the graph's env:).")] = None,
    env_module: EnvModule = None,
    env_spec: EnvSpec = None,
) -> None:
    """Validate a graph against an env and print its nodes, edges and DAG generations."""
    from mood_cli.envs.real import check_env_id
    from mood_cli.graphs.check import check_graph, format_check
    from mood_cli.graphs.format import load_graph

    def go():
        g = load_graph(graph)
        env_id = _env(env, env_module) or g.env
        if not env_id:
            raise MoodError(f"graph {graph} names no env: pass --env ENV (e.g. --env Hopper-v5)")
        check_env_id(env_id, f"graph {graph}")  # a file's MODULE:EnvId is imported only if the user named it
        return check_graph(g, env_id, str(env_spec) if env_spec else None)

    res = guarded(go)
    for w in res.warnings:
        console.print(f"[bold yellow]warning:[/] {w}", highlight=False, markup=True, soft_wrap=True)
    for line in format_check(res):
        typer.echo(line)


@graph_app.command("show")
def show(
    graph: GraphArg,
    output: Annotated[Path | None, typer.Option("-o", "--output", help="PNG to write (default: "
                                                                      "<graph name>.png here).")] = None,
) -> None:
    """Draw a graph's adjacency as a labelled heat map (children by row, parents by column) in a PNG."""
    from mood_cli.graphs.draw import draw_graph
    from mood_cli.graphs.format import load_graph

    out = output or Path(graph.with_suffix(".png").name)
    guarded(lambda: draw_graph(load_graph(graph), out))
    typer.echo(f"wrote {out}")


@graph_app.command("derive")
def derive(
    env: Annotated[str, typer.Option(help="Gymnasium env id, e.g. Walker2d-v5, Ant-v5 (a non-MuJoCo env gets the "
                                          "complete DAG), or your own as MODULE:EnvId.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="YAML graph to write.")],
    threshold: Annotated[float, typer.Option(help="Couple joints of different branches when their normalised "
                                                  "inverse inertia exceeds this (0: every joint, 1: tree only).")]
    = 0.1,
    env_module: EnvModule = None,
    env_spec: EnvSpec = None,
) -> None:
    """Write a starting causal graph for an env, derived from its compiled MuJoCo model (else the complete DAG)."""
    from mood_cli.graphs.derive import write_derived

    derived = guarded(lambda: write_derived(_env(env, env_module), output, threshold,
                                            str(env_spec) if env_spec else None))
    g = derived.graph
    typer.echo(f"wrote {output}: {len(g.variables)} variables, {len(g.edges)} edges, "
               f"{len(g.generations())} generations; check it with `mood graph check {output}`")


@graph_app.command("complete")
def complete(
    env: Annotated[str, typer.Option(help="Env id whose variable names the graph uses, e.g. Hopper-v5.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="YAML graph to write.")],
    env_module: EnvModule = None,
    env_spec: EnvSpec = None,
) -> None:
    """Write the complete time-ordered DAG (no causal knowledge; the MOOD-RL baseline's graph)."""
    from mood_cli.graphs.complete import write_complete

    g = guarded(lambda: write_complete(_env(env, env_module), output, str(env_spec) if env_spec else None))
    typer.echo(f"wrote {output}: {len(g.variables)} variables, {len(g.edges)} edges, "
               f"{len(g.generations())} generations")
