"""Check a causal graph against an env: dimensions, names, acyclicity, isolated variables, and a summary.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from mood_cli.envs.real import env_facts
from mood_cli.graphs.format import CausalGraph

__all__ = ["GraphCheck", "check_graph", "format_check"]


@dataclass
class GraphCheck:
    """The outcome of :func:`check_graph`: a valid graph's summary and any warnings."""

    source: str
    env_id: str
    nodes: int
    edges: int
    blocks: dict[str, int]
    generations: list[list[str]]
    warnings: list[str] = field(default_factory=list)


def _name_warnings(kind: str, have: tuple[str, ...], want: list[str], env_id: str) -> list[str]:
    diff = [(i, h, w) for i, (h, w) in enumerate(zip(have, want, strict=True)) if h != w]
    if not diff:
        return []
    shown = ", ".join(f"{i}: '{h}' (env: '{w}')" for i, h, w in diff[:4])
    more = f" and {len(diff) - 4} more" if len(diff) > 4 else ""
    return [f"{len(diff)} {kind} name(s) differ from {env_id}'s observation layout ({shown}{more}); the "
            "dimensions match so the graph is usable, but check that each name sits at the right index"]


def check_graph(graph: CausalGraph, env_id: str, spec_file: str | None = None) -> GraphCheck:
    """Validate ``graph`` against ``env_id``; raise :class:`MoodError` if it cannot be used there.

    Acyclicity, known names and time order are checked when the graph is built; here the
    dimensions must match the env's (an error), names that differ from the env's layout
    and variables with no edge at all are warnings. Any env :func:`~mood_cli.envs.real.env_facts`
    accepts works (its names from ``spec_file``, the MuJoCo model, or ``s0, s1, ...``).
    """
    facts = env_facts(env_id, spec_file)
    graph.check_dims(facts["obs_dim"], facts["act_dim"], env_id)
    warnings: list[str] = []
    if graph.env and graph.env.rpartition(":")[2] != env_id.rpartition(":")[2]:
        warnings.append(f"the graph says env: {graph.env} but is checked against {env_id}")
    warnings += _name_warnings("state", graph.state, facts["state_names"], env_id)
    warnings += _name_warnings("action", graph.action, facts["action_names"], env_id)
    isolated = graph.isolated()
    if isolated:
        warnings.append(f"isolated variable(s) {', '.join(isolated)}: no parents and no children, so the flow "
                        "models each as independent of everything; add the edges the physics implies")
    n, m = len(graph.state), len(graph.action)
    return GraphCheck(graph.source, env_id, len(graph.variables), len(graph.edges),
                      {"state": n, "action": m, "next state": n, "reward": 1}, graph.generations(), warnings)


def format_check(res: GraphCheck) -> list[str]:
    """The summary lines ``mood graph check`` prints."""
    blocks = ", ".join(f"{v} {k}" for k, v in res.blocks.items())
    lines = [f"{res.source}: valid causal graph for {res.env_id}",
             f"  nodes {res.nodes} ({blocks}), edges {res.edges}",
             f"  generations {len(res.generations)} (sequential passes of each flow layer's inverse):"]
    lines += [f"    {i + 1}: {', '.join(gen)}" for i, gen in enumerate(res.generations)]
    return lines
