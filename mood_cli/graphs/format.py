"""Causal graphs over the tuple ``(s, a, s', r)``: the YAML format, validation and adjacency.

A graph file names the state and action variables and lists each variable's parents::

    env: InvertedPendulum-v5          # optional: the env whose layout the names follow
    state: [cart_x, pole_angle, cart_vel, pole_angvel]
    action: [force]
    parents:                          # child: [parents]; next-state names are next_<state>
      next_cart_vel: [cart_vel, pole_angle, pole_angvel, force]
      reward: [next_pole_angle]

The variables, in the flow's order, are ``state + action + next_<state> + [reward]``.
A variable that is never a child is a root. Rules: names are unique; every name is
known; no self-loops, duplicate edges or cycles; and time flows forward: no ``next_*``
variable or ``reward`` may be a parent of a state or action variable.

Example:
    >>> g = CausalGraph(state=("x", "v"), action=("f",),
    ...                 parents={"next_x": ("x", "v"), "next_v": ("v", "f"), "reward": ("next_x",)})
    >>> g.adjacency().int()[4]          # next_v depends on v, f (and itself, the diagonal)
    tensor([0, 1, 1, 0, 1, 0], dtype=torch.int32)
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
import yaml

from mood_cli.core.errors import MoodError
from mood_cli.core.yaml_files import read_yaml

__all__ = ["CausalGraph", "load_graph", "REWARD", "next_name"]

REWARD = "reward"
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def next_name(state: str) -> str:
    return f"next_{state}"


@dataclass(frozen=True)
class CausalGraph:
    """A validated DAG over ``(s, a, s', r)``; construct it with :func:`load_graph` or directly."""

    state: tuple[str, ...]
    action: tuple[str, ...]
    parents: dict[str, tuple[str, ...]] = field(default_factory=dict)
    env: str | None = None
    source: str = "<graph>"

    def __post_init__(self) -> None:
        self._validate()

    @property
    def variables(self) -> list[str]:
        return [*self.state, *self.action, *map(next_name, self.state), REWARD]

    @property
    def edges(self) -> list[tuple[str, str]]:
        """(parent, child) pairs."""
        return [(p, c) for c, ps in self.parents.items() for p in ps]

    def _fail(self, msg: str) -> None:
        raise MoodError(f"graph {self.source}: {msg}")

    def _validate(self) -> None:
        names = [*self.state, *self.action]
        for n in names:
            if not isinstance(n, str) or not _NAME.match(n):
                self._fail(f"variable name {n!r} is not an identifier: use letters, digits and _")
            if n == REWARD or n.startswith("next_"):
                self._fail(f"variable name '{n}' is reserved: 'reward' and next_* are made from the state")
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            self._fail(f"variable(s) {', '.join(dup)} named twice: names must be unique")
        if not self.state or not self.action:
            self._fail("needs at least one state and one action variable")
        known = set(self.variables)
        index = {v: i for i, v in enumerate(self.variables)}
        early = set(names)
        for child, ps in self.parents.items():
            if child not in known:
                self._fail(f"unknown variable '{child}' in parents: known are {', '.join(self.variables)}")
            seen: set[str] = set()
            for p in ps:
                if p not in known:
                    self._fail(f"unknown parent '{p}' of '{child}': known are {', '.join(self.variables)}")
                if p == child:
                    self._fail(f"self-loop on '{child}': a variable cannot be its own parent")
                if p in seen:
                    self._fail(f"duplicate edge {p} -> {child}: list each parent once")
                seen.add(p)
                if child in early and p not in early:
                    self._fail(f"edge {p} -> {child} runs backwards in time: next-state and reward "
                               "variables cannot cause the current state or action")
        if not self.edges:
            self._fail("has no edges: a flow over independent variables learns nothing causal; add parents")
        order = self.generations()
        if sum(map(len, order)) != len(index):
            placed = {v for g in order for v in g}
            cyc = [v for v in self.variables if v not in placed]
            self._fail(f"has a cycle through {', '.join(cyc)}: a causal graph must be acyclic")

    def adjacency(self) -> torch.Tensor:
        """(D, D) bool with ``A[i, j]`` True when variable j is a parent of i; diagonal True."""
        index = {v: i for i, v in enumerate(self.variables)}
        A = torch.eye(len(index), dtype=torch.bool)
        for p, c in self.edges:
            A[index[c], index[p]] = True
        return A

    def generations(self) -> list[list[str]]:
        """Topological generations (Kahn); nodes on a cycle are left out."""
        indeg = {v: 0 for v in self.variables}
        children: dict[str, list[str]] = {v: [] for v in self.variables}
        for p, c in self.edges:
            if p in indeg and c in indeg:
                indeg[c] += 1
                children[p].append(c)
        gen = [v for v in self.variables if indeg[v] == 0]
        out = []
        while gen:
            out.append(gen)
            nxt = []
            for v in gen:
                for c in children[v]:
                    indeg[c] -= 1
                    if indeg[c] == 0:
                        nxt.append(c)
            gen = nxt
        return out

    def isolated(self) -> list[str]:
        """Variables with neither parents nor children."""
        touched = {v for e in self.edges for v in e}
        return [v for v in self.variables if v not in touched]

    def check_dims(self, obs_dim: int, act_dim: int, where: str) -> None:
        if len(self.state) != obs_dim or len(self.action) != act_dim:
            self._fail(f"has {len(self.state)} state and {len(self.action)} action variables but {where} has "
                       f"{obs_dim} and {act_dim}: use the graph written for that env")

    def to_dict(self) -> dict[str, Any]:
        return {"env": self.env, "state": list(self.state), "action": list(self.action),
                "parents": {c: list(ps) for c, ps in self.parents.items()}}

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "<graph>") -> CausalGraph:
        if not isinstance(d, dict):
            raise MoodError(f"graph {source}: the file must be a YAML mapping with keys state, action, parents")
        missing = [k for k in ("state", "action", "parents") if k not in d]
        if missing:
            raise MoodError(f"graph {source}: missing key(s) {', '.join(missing)}; see graphs/README.md")
        extra = sorted(set(d) - {"env", "state", "action", "parents", "description"})
        if extra:
            raise MoodError(f"graph {source}: unknown key(s) {', '.join(extra)}: allowed are env, description, "
                            "state, action, parents")
        for k in ("state", "action"):
            if not isinstance(d[k], list):
                raise MoodError(f"graph {source}: '{k}' must be a list of names")
        ps = d["parents"] or {}
        if not isinstance(ps, dict) or not all(isinstance(v, list | type(None)) for v in ps.values()):
            raise MoodError(f"graph {source}: 'parents' must map each child to a list of parent names")
        return cls(state=tuple(d["state"]), action=tuple(d["action"]),
                   parents={str(c): tuple(v or ()) for c, v in ps.items()}, env=d.get("env"), source=source)


class _DuplicateKey(MoodError):
    """A mapping with the same key twice (PyYAML would silently keep the last)."""


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a mapping with the same key twice (PyYAML keeps the last)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise _DuplicateKey(f"key '{key}' appears twice at line {key_node.start_mark.line + 1}: "
                                "merge the two entries into one")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


def load_graph(path: str | Path) -> CausalGraph:
    """Read a graph with a safe YAML loader (no tags, no code; duplicate keys refused) and validate it."""
    path = Path(path)
    if not path.is_file():
        raise MoodError(f"graph file {path} does not exist: pass one of graphs/*.yaml or your own")
    try:
        raw = read_yaml(path, "graph", _UniqueKeyLoader)
    except _DuplicateKey as exc:
        raise MoodError(f"graph {path}: {exc}") from None
    return CausalGraph.from_dict(raw, source=str(path))
