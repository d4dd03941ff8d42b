"""Tools over causal graphs: check one against an env, draw it, derive one from a MuJoCo model.

- :func:`check_graph` validates a graph against an env (dimensions, names, acyclicity,
  isolated variables) and summarises it (nodes, edges, topological generations).
- :func:`draw_graph` writes the adjacency as a labelled heat map with the s / a / s' / r
  blocks separated and named.
- :func:`derive_graph` builds a starting graph from the compiled model of a gymnasium
  MuJoCo env (joints, the body tree, actuator transmissions, contact filters) and
  :func:`derived_yaml` writes it with one comment per edge group saying which rule made it.

Which observation variable is which coordinate is found by matching values
(:mod:`mood_cli.envs.layout`): ``qpos[k:]`` (the first ``k`` root coordinates unobserved), then
``qvel``, then per-body or per-dof arrays such as Ant's contact forces ``cfrc_ext``. A free joint
has 7 qpos (x, y, z, quaternion) and 6 qvel (linear, angular), a ball joint 4 and 3, a hinge or a
slide 1 and 1: each coordinate maps to its own variable. An env that is not MuJoCo, or whose
observation is not that concatenation (sines and cosines of angles, fingertip positions), gets the
complete time-ordered DAG (:mod:`mood_cli.graphs.complete`) with a note that no structure was known.

The derivation rules (each one a line of physics):

1. the policy acts on the observed state: every state variable is a parent of every action;
2. two joints are coupled through the kinematic tree when one is an ancestor of the other
   (the non-zero pattern of the joint-space inertia matrix M), across branches when their
   normalised inverse inertia M^-1 exceeds a threshold (a floating torso links the legs),
   and through contacts when bodies they move can touch each other; a next joint velocity
   depends on the velocities and positions of the joints coupled to it and on the
   actuators that drive them;
   a slide joint's position (and a free joint's x, y, z) enters only through its range limit or
   contacts of the bodies it moves (translation invariance), a hinge's (and a free or ball joint's
   orientation) always (gravity, configuration-dependent M);
3. a next joint position depends on its own position coordinates and on everything its velocity
   depends on: the velocity changes within the step (several integrator substeps);
4. the reward depends on the forward velocity (both vx and next_vx: the x displacement over
   the step lies between them), on every action (control cost) and on the next-state
   variables of the env's one-variable healthy ranges (the alive bonus stops when they fail);
   for an env whose reward terms mood does not know, on every s, a and s' variable;
5. a next per-body quantity (contact force, inertia, velocity of a body) depends on the causes of
   the next velocities of the joints that move that body, a next per-dof one on those of its joint.
"""

from __future__ import annotations

import re
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from mood_cli.core.artifacts import atomic_write
from mood_cli.core.errors import MoodError
from mood_cli.envs.layout import JOINT_TYPES, ObservationLayout, observation_layout
from mood_cli.envs.real import env_facts, make_env
from mood_cli.graphs.complete import complete_graph
from mood_cli.graphs.format import REWARD, CausalGraph, next_name

__all__ = [
    "DEFAULT_THRESHOLD", "RewardTerms", "EdgeGroup", "DerivedGraph", "inverse_inertia_coupling", "derive_graph",
    "derived_yaml", "write_derived",
]

DEFAULT_THRESHOLD = 0.1  # normalised inverse inertia above which two joints of different branches are coupled


@dataclass(frozen=True)
class RewardTerms:
    """Which terms the env's reward has (the compiled model cannot tell; the env's docs do)."""

    forward: bool
    control: bool


REWARD_TERMS: dict[str, RewardTerms] = {
    "InvertedPendulum-v5": RewardTerms(forward=False, control=False),  # +1 while |angle| <= 0.2
    "Hopper-v5": RewardTerms(forward=True, control=True),              # healthy + dx/dt - 1e-3 |a|^2
    "Walker2d-v5": RewardTerms(forward=True, control=True),            # healthy + dx/dt - 1e-3 |a|^2
    "HalfCheetah-v5": RewardTerms(forward=True, control=True),         # dx/dt - 0.1 |a|^2
    "Swimmer-v5": RewardTerms(forward=True, control=True),             # dx/dt - 1e-4 |a|^2
}


@dataclass
class EdgeGroup:
    """Edges written together under one comment: ``child: [parents]``."""

    comment: list[str]
    parents: dict[str, list[str]]


@dataclass
class DerivedGraph:
    """A graph made by :func:`derive_graph`, with the header and grouped edges of its YAML."""

    graph: CausalGraph
    header: list[str]
    groups: list[EdgeGroup]
    description: str = ""


def _names(model: Any, kind: str, n: int) -> list[str]:
    import mujoco

    obj = {"joint": mujoco.mjtObj.mjOBJ_JOINT, "body": mujoco.mjtObj.mjOBJ_BODY}[kind]
    return [mujoco.mj_id2name(model, obj, i) or f"{kind}{i}" for i in range(n)]


def _can_collide(model: Any, g1: int, g2: int) -> bool:
    return bool((model.geom_contype[g1] & model.geom_conaffinity[g2])
                or (model.geom_contype[g2] & model.geom_conaffinity[g1]))


def _wrap(text: str, width: int = 104) -> list[str]:
    """Comment lines of at most ``width`` characters that never split "(rule N)" or a hyphenated word."""
    text = re.sub(r"\(rule (\d)\)", "(rule\u00a0\\1)", text)
    return [line.replace("\u00a0", " ") for line in textwrap.wrap(text, width, break_on_hyphens=False)]


def _fmt(names: list[str]) -> str:
    return ", ".join(names) if names else "none"


def inverse_inertia_coupling(model: Any, samples: int = 32, seed: int = 0) -> np.ndarray:
    """(nv, nv) max over configurations of ``|M^-1_ij| / sqrt(M^-1_ii M^-1_jj)``.

    M is the joint-space inertia matrix; ``M^-1`` maps generalised forces to accelerations,
    so the normalised entry says how strongly a force on dof j accelerates dof i (1: rigidly
    linked, 0: independent). It is taken at the model's reference pose and at ``samples``
    poses with every limited hinge drawn uniformly in its range (a fixed seed: derive is
    deterministic); with a floating base it is the same for any root position and pitch.
    """
    import mujoco

    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    out = np.zeros((model.nv, model.nv))
    hinges = [j for j in range(model.njnt) if model.jnt_limited[j] and int(model.jnt_type[j]) == 3]
    for k in range(samples + 1):
        data.qpos[:] = model.qpos0
        if k:
            for j in hinges:
                data.qpos[model.jnt_qposadr[j]] = rng.uniform(*model.jnt_range[j])
        mujoco.mj_forward(model, data)
        inv = np.zeros((model.nv, model.nv))
        mujoco.mj_solveM(model, data, inv, np.eye(model.nv))
        scale = np.sqrt(np.abs(np.diag(inv)))
        out = np.maximum(out, np.abs(inv) / np.outer(scale, scale))
    return out


@dataclass
class _Model:
    """A compiled MuJoCo model read once: joints, bodies, couplings and the observation variables."""

    model: Any
    layout: ObservationLayout
    state: list[str]
    action: list[str]
    frame_skip: int
    joints: list[str]
    bodies: list[str]
    kind: dict[int, str]
    pos: dict[int, list[tuple[int, str]]]  # (coordinate within the joint, observed variable)
    vel: dict[int, list[str]]


_COORDS = {"free": (7, 6), "ball": (4, 3)}


def _read_model(env_id: str, spec_file: str | None) -> tuple[_Model | None, dict[str, Any], str]:
    """The model of ``env_id`` with its observation layout; ``None`` and the reason when there is none."""
    import mujoco

    facts = env_facts(env_id, spec_file)
    env = make_env(env_id)
    try:
        model = getattr(env.unwrapped, "model", None)
        if not isinstance(model, mujoco.MjModel):
            return None, facts, f"{env_id} is not a MuJoCo env"
        layout = observation_layout(env)
        frame_skip = int(getattr(env.unwrapped, "frame_skip", 1))
    finally:
        env.close()
    if layout is None:
        return None, facts, (f"{env_id}'s observation is not qpos then qvel (then per-body arrays) of its MuJoCo "
                             "model, so its variables cannot be matched to joints")
    state = facts["state_names"]
    kind = {j: JOINT_TYPES[int(model.jnt_type[j])] for j in range(model.njnt)}
    pos, vel = {}, {}
    for j in range(model.njnt):
        nq, nv = _COORDS.get(kind[j], (1, 1))
        p, d = int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
        pos[j] = [(c, state[i]) for c in range(nq) if (i := layout.qpos_index(p + c)) is not None]
        vel[j] = [state[layout.qvel_index(model.nq, d + c)] for c in range(nv)]
    return _Model(model, layout, state, facts["action_names"], frame_skip, _names(model, "joint", model.njnt),
                  _names(model, "body", model.nbody), kind, pos, vel), facts, ""


@dataclass
class _Coupling:
    """Which joints are coupled to which (rule 2), and why."""

    moves: dict[int, set[int]]  # body -> the joints that move it
    tree: dict[int, set[int]]
    inertia: dict[int, set[int]]
    contact: dict[int, set[int]]
    strength: np.ndarray  # (njnt, njnt) max normalised inverse inertia over the joints' dofs
    contact_pairs: list[str]

    def coupled(self, j: int) -> list[int]:
        return sorted(self.tree[j] | self.inertia[j] | self.contact[j])


def _couplings(m: _Model, threshold: float) -> _Coupling:
    """Tree relatives, inverse-inertia coupling above ``threshold``, and contacts between moving bodies."""
    model, nj, gb = m.model, m.model.njnt, m.model.geom_bodyid

    def ancestors(j: int) -> set[int]:
        out, d = set(), int(model.dof_parentid[model.jnt_dofadr[j]])
        while d >= 0:
            out.add(int(model.dof_jntid[d]))
            d = int(model.dof_parentid[d])
        return out - {j}

    def chain(b: int) -> set[int]:  # the joints that move body b: its own and its ancestors'
        up = {b}
        while b != 0:
            b = int(model.body_parentid[b])
            up.add(b)
        return {j for j in range(nj) if int(model.jnt_bodyid[j]) in up}

    anc = {j: ancestors(j) for j in range(nj)}
    moves = {b: chain(b) for b in range(model.nbody)}
    tree = {j: {j} | anc[j] | {k for k in range(nj) if j in anc[k]} for j in range(nj)}
    C = inverse_inertia_coupling(model)
    dofs = [np.flatnonzero(model.dof_jntid == j) for j in range(nj)]
    strength = np.array([[C[np.ix_(dofs[j], dofs[k])].max() for k in range(nj)] for j in range(nj)])
    inertia = {j: {k for k in range(nj) if k not in tree[j] and strength[j, k] > threshold} for j in range(nj)}
    contact: dict[int, set[int]] = {j: set() for j in range(nj)}
    pairs: list[str] = []
    for g1 in range(model.ngeom):  # two moving bodies that can touch couple every joint that moves either
        for g2 in range(g1 + 1, model.ngeom):
            b1, b2 = int(gb[g1]), int(gb[g2])
            if b1 == b2 or 0 in (b1, b2) or model.body_parentid[b1] == b2 or model.body_parentid[b2] == b1:
                continue
            if _can_collide(model, g1, g2):
                both = moves[b1] | moves[b2]
                for j in both:
                    contact[j] |= both - tree[j] - inertia[j]
                pairs.append(f"{m.bodies[b1]}-{m.bodies[b2]}")
    return _Coupling(moves, tree, inertia, contact, strength, pairs)


def _position_reasons(m: _Model, cp: _Coupling) -> dict[int, dict[int, str]]:
    """For each joint, its coordinates whose value enters the accelerations, with the reason (rule 2)."""
    model, gb = m.model, m.model.geom_bodyid
    out: dict[int, dict[int, str]] = {}
    for j in range(model.njnt):
        moved = {b for b in range(model.nbody) if j in cp.moves[b]}
        touches = any(_can_collide(model, g1, g2) for g1 in range(model.ngeom) for g2 in range(model.ngeom)
                      if gb[g1] in moved and gb[g2] not in moved)
        coords = _COORDS.get(m.kind[j], (1, 1))[0]
        out[j] = {}
        for c in range(coords):
            rotation = m.kind[j] in ("hinge", "ball") or (m.kind[j] == "free" and c >= 3)
            if rotation:
                out[j][c] = "gravity and the configuration-dependent inertia"
            elif touches:
                out[j][c] = "contacts of the bodies it moves"
            elif model.jnt_limited[j]:
                out[j][c] = "its range limit"
    return out


def _actuators(m: _Model) -> tuple[dict[int, list[str]], list[str]]:
    """The actions driving each joint; an actuator without a joint transmission drives every joint."""
    import mujoco

    model = m.model
    drives: dict[int, list[str]] = {j: [] for j in range(model.njnt)}
    other = []
    for k in range(model.nu):
        if int(model.actuator_trntype[k]) in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            drives[int(model.actuator_trnid[k][0])].append(m.action[k])
        else:
            other.append(m.action[k])
            for j in drives:
                drives[j].append(m.action[k])
    return drives, other


def _joint_groups(m: _Model, cp: _Coupling, threshold: float) -> tuple[list[EdgeGroup], dict[int, list[str]]]:
    """One edge group per joint (rules 2 and 3), and the parents of each joint's next velocity."""
    model = m.model
    reasons, (drives, _) = _position_reasons(m, cp), _actuators(m)
    integrator = {0: "semi-implicit Euler", 1: "RK4", 2: "implicit", 3: "implicitfast"}.get(
        int(model.opt.integrator), "the integrator")
    groups, causes = [], {}
    for j in range(model.njnt):
        cj = cp.coupled(j)
        drive = list(dict.fromkeys(a for k in cj for a in drives[k]))
        why: dict[str, list[str]] = {}
        entering = []
        for k in cj:
            for c, v in m.pos[k]:
                if c in reasons[k]:
                    entering.append(v)
                    why.setdefault(reasons[k][c], []).append(v)
        par = entering + [v for k in cj for v in m.vel[k]] + drive
        causes[j] = par
        body = int(model.jnt_bodyid[j])
        links = [f"tree: {_fmt([m.joints[k] for k in sorted(cp.tree[j] - {j})])}"]
        if cp.inertia[j]:
            links.append("inverse inertia > " + f"{threshold:g}: " + ", ".join(
                f"{m.joints[k]} ({cp.strength[j, k]:.2f})" for k in sorted(cp.inertia[j])))
        if cp.contact[j]:
            links.append(f"contacts: {_fmt([m.joints[k] for k in sorted(cp.contact[j])])}")
        vels = ", ".join(f"next_{v}" for v in m.vel[j])
        text = (f"{m.joints[j]} ({m.kind[j]} on body {m.bodies[body]}, child of "
                f"{m.bodies[int(model.body_parentid[body])]}) is coupled to other joints by the {'; '.join(links)}. "
                f"Driven by {_fmt(drive)}. Positions that enter its acceleration: "
                f"{'; '.join(f'{_fmt(v)} ({r})' for r, v in why.items()) or 'none'}. "
                f"{vels} <- those velocities, positions and actuators (rule 2).")
        group = {next_name(v): par for v in m.vel[j]}
        own = [v for _, v in m.pos[j]]
        if own:
            text += (f" {', '.join(f'next_{v}' for v in own)} <- {_fmt(own)} and the same causes: the velocity "
                     f"changes within the step ({m.frame_skip} substeps of {integrator}) (rule 3).")
            group = {**{next_name(v): [*own, *[p for p in par if p not in own]] for v in own}, **group}
        groups.append(EdgeGroup(_wrap(text), group))
    return groups, causes


def _extra_group(m: _Model, cp: _Coupling, causes: dict[int, list[str]]) -> list[EdgeGroup]:
    """Rule 5: next per-body and per-dof observations (contact forces, ...) <- their joints' causes."""
    model, lay = m.model, m.layout
    if not lay.owners:
        return []
    first = model.nq - lay.excluded + model.nv
    parents: dict[str, list[str]] = {}
    for t, (per, i) in enumerate(lay.owners):
        joints = sorted(cp.moves[i]) if per == "body" else [int(model.dof_jntid[i])]
        par = list(dict.fromkeys(p for j in joints for p in causes[j])) or list(m.action)
        parents[next_name(m.state[first + t])] = par
    segments = ", ".join(f"{label} ({n})" for label, n in lay.extras)
    text = (f"Per-body and per-dof observations after qvel: {segments}. Each next value <- the causes of the next "
            "velocities of the joints that move its body (or of its dof's joint) (rule 5).")
    return [EdgeGroup(_wrap(text), parents)]


def _reward_group(env_id: str, m: _Model, facts: dict[str, Any]) -> EdgeGroup:
    """Rule 4: the reward's parents from its known terms, else every s, a and s' variable."""
    terms = REWARD_TERMS.get(env_id.rpartition(":")[2])
    if terms is None:
        rparents = [*m.state, *m.action, *(next_name(s) for s in m.state)]
        return EdgeGroup(_wrap(f"Reward: mood does not know the terms of {env_id}'s reward, so every state, action "
                               "and next-state variable is a parent (rule 4)."), {REWARD: rparents})
    model = m.model
    healthy = [m.state[c["dims"][0]] for c in facts["termination"] or [] if len(c["dims"]) == 1]
    rparents, why = [], []
    if terms.forward:
        root_x = [j for j in range(model.njnt) if m.kind[j] in ("slide", "free")
                  and model.body_parentid[model.jnt_bodyid[j]] == 0
                  and (m.kind[j] == "free" or abs(model.jnt_axis[j][0]) > 0.99)]
        if not root_x:
            raise MoodError(f"{env_id} has no root slide joint along x: derive cannot find the forward velocity")
        vx = m.vel[root_x[0]][0]
        rparents += [vx, next_name(vx)]
        why.append(f"forward velocity (the x displacement over the step / dt lies between {vx} and next_{vx})")
    if terms.control:
        rparents += list(m.action)
        why.append("control cost (every action)")
    if healthy:
        rparents += [next_name(h) for h in healthy]
        why.append(f"healthy ranges of {', '.join(healthy)} (the alive bonus stops when one fails)")
    return EdgeGroup(_wrap(f"Reward: {'; '.join(why)} (rule 4)."), {REWARD: rparents})


def _header(env_id: str, m: _Model, cp: _Coupling, threshold: float) -> list[str]:
    """The YAML header: provenance, the observation layout, joints, actuators, contacts, the rules."""
    import gymnasium
    import mujoco

    model, lay, gb = m.model, m.layout, m.model.geom_bodyid
    layout = (f"qpos[{lay.excluded}:{model.nq}] then qvel[0:{model.nv}]"
              + (f" (qpos[0:{lay.excluded}] not observed)" if lay.excluded else "")
              + "".join(f", then {label} ({n})" for label, n in lay.extras))
    header = [f"Causal graph of {env_id} derived by `mood graph derive --threshold {threshold:g}` from the",
              f"compiled MuJoCo model (gymnasium {gymnasium.__version__}, mujoco {mujoco.__version__}). A starting "
              "point: edit it to", "encode what you know, then run `mood graph check`.", ""]
    header += _wrap(f"Observation layout: {layout}; dt = {m.frame_skip} x {model.opt.timestep:g} s.")
    for j in range(model.njnt):
        p, d = int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
        nq, nv = _COORDS.get(m.kind[j], (1, 1))
        qp = f"qpos[{p}]" if nq == 1 else f"qpos[{p}:{p + nq}]"
        qv = f"qvel[{d}]" if nv == 1 else f"qvel[{d}:{d + nv}]"
        where = qp + (f" -> {', '.join(v for _, v in m.pos[j])}" if m.pos[j] else " (not observed)")
        header.append(f"  {m.joints[j]:<18} {m.kind[j]:<6} body {m.bodies[model.jnt_bodyid[j]]:<12}"
                      f"{where}, {qv} -> {', '.join(m.vel[j])}")
    for k in range(model.nu):
        target = (m.joints[int(model.actuator_trnid[k][0])] if int(model.actuator_trntype[k]) == 0
                  else "every joint (no joint transmission)")
        header.append(f"  actuator {m.action[k]:<14} drives {target} (gear {model.actuator_gear[k][0]:g})")
    world = [m.bodies[b] for b in range(1, model.nbody) if any(
        _can_collide(model, g1, g2) for g1 in range(model.ngeom) for g2 in range(model.ngeom)
        if gb[g1] == b and gb[g2] == 0)]
    header += _wrap(f"Contacts between moving bodies: {_fmt(cp.contact_pairs)}; with the world: {_fmt(world)} (a "
                    "contact with the world acts along the chain of joints that move the touching body, which the "
                    "tree already couples; two bodies touching the world at once close a loop through it, which "
                    "this rule leaves out).")
    header += ["", "Rules: (1) state -> action; (2) a next velocity <- the velocities, positions and actuators of",
               "the joints coupled to it (tree relatives, inverse-inertia coupling above the threshold, contacts);",
               "(3) a next position <- its position and the causes of its velocity; (4) reward <- forward",
               "velocity, actions (control cost), healthy next-state variables; (5) next per-body observations",
               "<- the causes of the joints that move the body."]
    return header


def _complete_derived(env_id: str, facts: dict[str, Any], reason: str) -> DerivedGraph:
    """The complete time-ordered DAG, for an env whose structure derive cannot read."""
    graph = complete_graph(facts["state_names"], facts["action_names"], env=env_id)
    header = [f"Causal graph of {env_id} written by `mood graph derive`: {reason}.",
              "No structure was known, so this is the complete time-ordered DAG (every variable a parent of",
              "every later one; order: state, action, next state, reward): it encodes no causal knowledge.",
              "Remove the edges the physics rules out, then run `mood graph check`."]
    text = ("Complete time-ordered DAG: each variable's parents are all the variables before it "
            "(no structure was known).")
    return DerivedGraph(graph, header, [EdgeGroup([text], {c: list(p) for c, p in graph.parents.items()})],
                        f"The complete time-ordered DAG for {env_id} (no structure was known).")


def derive_graph(env_id: str, threshold: float = DEFAULT_THRESHOLD, spec_file: str | None = None) -> DerivedGraph:
    """A starting causal graph for a gymnasium env, read from its compiled MuJoCo model.

    Two joints are coupled (rule 2) when one is an ancestor of the other in the kinematic
    tree, when their normalised inverse inertia (:func:`inverse_inertia_coupling`) exceeds
    ``threshold`` (the floating torso links the branches of a tree), or when bodies they
    move can touch each other. ``threshold`` 0 couples every joint with every other; a
    threshold of 1 or more keeps the tree relations only. An env without a MuJoCo model whose
    observation maps to joints gets the complete DAG (:func:`_complete_derived`).
    """
    if not threshold >= 0:
        raise MoodError(f"--threshold must be >= 0, got {threshold}: 0 couples every joint, 1 only tree relatives")
    m, facts, reason = _read_model(env_id, spec_file)
    if m is None:
        return _complete_derived(env_id, facts, reason)
    cp = _couplings(m, threshold)
    joint_groups, causes = _joint_groups(m, cp, threshold)
    groups = [EdgeGroup(["Policy: the actions are chosen from the observed state (rule 1)."],
                        {a: list(m.state) for a in m.action}), *joint_groups, *_extra_group(m, cp, causes),
              _reward_group(env_id, m, facts)]
    parents = {c: tuple(ps) for g in groups for c, ps in g.parents.items()}
    graph = CausalGraph(state=tuple(m.state), action=tuple(m.action), parents=parents, env=env_id,
                        source=f"<derived {env_id}>")
    return DerivedGraph(graph, _header(env_id, m, cp, threshold), groups,
                        f"Derived from the compiled MuJoCo model of {env_id}.")


def _flow_list(key: str, names: list[str], width: int = 116) -> list[str]:
    """``key [a, b, ...]`` as YAML flow-sequence lines no wider than ``width``."""
    body = textwrap.wrap(", ".join(names), width - len(key) - 1, break_on_hyphens=False)
    pad = " " * (len(key) + 1)
    return [f"{key}[{body[0]}" if i == 0 else f"{pad}{line}" for i, line in enumerate(body[:-1])] + \
        ([f"{key}[{body[0]}]"] if len(body) == 1 else [f"{pad}{body[-1]}]"])


def derived_yaml(derived: DerivedGraph) -> str:
    """The YAML text of a derived graph, with its header and one comment per edge group."""
    g = derived.graph
    lines = [f"# {h}".rstrip() for h in derived.header]
    lines += [f"env: {g.env}", f"description: {derived.description or 'Derived by mood graph derive.'}",
              *_flow_list("state: ", list(g.state)), *_flow_list("action: ", list(g.action)), "parents:"]
    for group in derived.groups:
        lines += ["", *(f"  # {c}" for c in group.comment)]
        for child, ps in group.parents.items():
            lines += _flow_list(f"  {child}: ", ps)
    text = "\n".join(lines) + "\n"
    back = CausalGraph.from_dict(yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader)), source=g.source)
    if set(back.edges) != set(g.edges):
        raise MoodError(f"internal error: the YAML of {g.source} does not round-trip")
    return text


def write_derived(env_id: str, output: str | Path, threshold: float = DEFAULT_THRESHOLD,
                  spec_file: str | None = None) -> DerivedGraph:
    """Derive the graph of ``env_id`` and write its YAML atomically to ``output``."""
    output = Path(output)
    if output.is_dir():
        raise MoodError(f"output {output} is a folder: pass a file path with -o, e.g. graphs/my_robot.yaml")
    derived = derive_graph(env_id, threshold, spec_file)
    text = derived_yaml(derived)
    with atomic_write(output) as tmp:
        tmp.write_text(text)
    return derived
