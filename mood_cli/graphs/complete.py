"""The complete time-ordered DAG over ``(s, a, s', r)``: the graph that encodes no causal knowledge.

Variables are ordered ``s_1..s_n, a_1..a_m, s'_1..s'_n, r`` and every variable is a parent of every
later one, so the adjacency is the full lower triangle:

.. math:: A_{ij} = [\\, j \\le i \\,]

Every ``s`` and ``a`` is a parent of every ``s'`` and ``r``; within ``s``, within ``a`` and within
``(s', r)`` the variables follow a fixed autoregressive order. A flow masked by it is an ordinary
MAF in one fixed order, so ``u_s`` and ``u_a`` are the same in ``F(s, a, s', r)`` and ``F(s, a, s, 0)``
exactly as under a causal graph: the MOOD-RL baseline then differs from MOOD-CRL only by the
edges the causal graph leaves out.

Example:
    >>> g = complete_graph(("x", "v"), ("f",))
    >>> g.adjacency().int().tolist()[-1], len(g.edges)
    ([1, 1, 1, 1, 1, 1], 15)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import yaml

from mood_cli.core.artifacts import atomic_write
from mood_cli.core.errors import MoodError
from mood_cli.graphs.format import CausalGraph

__all__ = ["complete_graph", "write_complete"]


def complete_graph(state: Sequence[str], action: Sequence[str], env: str | None = None) -> CausalGraph:
    """The complete DAG in the order ``state + action + next_<state> + [reward]``."""
    shell = CausalGraph(state=tuple(state), action=tuple(action), parents={"reward": (state[0],)}, env=env,
                        source="<complete graph>")
    names = shell.variables
    parents = {child: tuple(names[:i]) for i, child in enumerate(names) if i > 0}
    return CausalGraph(state=tuple(state), action=tuple(action), parents=parents, env=env,
                       source="<complete graph>")


def write_complete(env_id: str, output: str | Path, spec_file: str | None = None) -> CausalGraph:
    """Write the complete DAG for ``env_id``'s variable names as a graph YAML file (atomically)."""
    from mood_cli.envs.real import env_facts

    output = Path(output)
    if output.is_dir():
        raise MoodError(f"output {output} is a folder: pass a file path with -o, e.g. graphs/complete.yaml")
    facts = env_facts(env_id, spec_file)
    graph = complete_graph(facts["state_names"], facts["action_names"], env=env_id)
    head = (f"# The complete time-ordered DAG for {env_id}: every variable is a parent of every later one\n"
            "# (order: state, action, next state, reward). It encodes no causal knowledge: a flow masked by it\n"
            "# is the MOOD-RL baseline. Written by `mood graph complete`.\n")
    with atomic_write(output) as tmp:
        tmp.write_text(head + yaml.safe_dump(graph.to_dict(), sort_keys=False, width=116))
    return graph
