"""Tools over causal graphs: check one against an env, draw it, derive one from a MuJoCo model.

- :func:`check_graph` validates a graph against an env (dimensions, names, acyclicity,
  isolated variables) and summarises it (nodes, edges, topological generations).
- :func:`draw_graph` writes the adjacency as a labelled heat map with the s / a / s' / r
  blocks separated and named.
- :func:`derive_graph` builds a starting graph from the compiled model of a gymnasium
  MuJoCo env (joints, the body tree, actuator transmissions, contact filters) and
  :func:`derived_yaml` writes it with one comment per edge group saying which rule made it.

The derivation rules (each one a line of physics):

1. the policy acts on the observed state: every state variable is a parent of every action;
2. two joints are coupled through the kinematic tree when one is an ancestor of the other
   (the non-zero pattern of the joint-space inertia matrix M), across branches when their
   normalised inverse inertia M^-1 exceeds a threshold (a floating torso links the legs),
   and through contacts when bodies they move can touch each other; a next joint velocity
   depends on the velocities and positions of the joints coupled to it and on the
   actuators that drive them;
   a slide joint's position enters only through its range limit or contacts of the bodies
   it moves (translation invariance), a hinge's always (gravity, configuration-dependent M);
3. a next joint position depends on its own position and on everything its velocity depends
   on: the velocity changes within the step (several integrator substeps);
4. the reward depends on the forward velocity (both vx and next_vx: the x displacement over
   the step lies between them), on every action (control cost) and on the next-state
   variables of the env's one-variable healthy ranges (the alive bonus stops when they fail).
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
from mood_cli.envs.real import make_env
from mood_cli.envs.specs import env_spec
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


_JOINT_TYPES = {2: "slide", 3: "hinge"}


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


def derive_graph(env_id: str, threshold: float = DEFAULT_THRESHOLD) -> DerivedGraph:
    """A starting causal graph for a gymnasium MuJoCo env, read from its compiled model.

    Two joints are coupled (rule 2) when one is an ancestor of the other in the kinematic
    tree, when their normalised inverse inertia (:func:`inverse_inertia_coupling`) exceeds
    ``threshold`` (the floating torso links the branches of a tree), or when bodies they
    move can touch each other. ``threshold`` 0 couples every joint with every other; a
    threshold of 1 or more keeps the tree relations only.
    """
    import gymnasium
    import mujoco

    if not threshold >= 0:
        raise MoodError(f"--threshold must be >= 0, got {threshold}: 0 couples every joint, 1 only tree relatives")
    spec = env_spec(env_id)
    env = make_env(env_id)
    try:
        model = getattr(env.unwrapped, "model", None)
        if not isinstance(model, mujoco.MjModel):
            raise MoodError(f"derive reads a MuJoCo model but {env_id} is not a MuJoCo env: write its graph by "
                            "hand (see graphs/README.md)")
        obs_dim = int(np.prod(env.observation_space.shape))
        frame_skip = int(getattr(env.unwrapped, "frame_skip", 1))
    finally:
        env.close()
    if env_id not in REWARD_TERMS:
        raise MoodError(f"derive knows the reward terms of {', '.join(REWARD_TERMS)} only, not {env_id}")
    if any(int(t) not in _JOINT_TYPES for t in model.jnt_type) or model.nq != model.nv:
        raise MoodError(f"{env_id} has free or ball joints: derive handles hinge and slide joints only")
    excluded = model.nq + model.nv - obs_dim
    if excluded not in (0, 1):
        raise MoodError(f"{env_id}'s observation ({obs_dim}) is not qpos (maybe without x) followed by qvel "
                        f"(nq {model.nq}, nv {model.nv}): derive cannot map it")
    joints, bodies = _names(model, "joint", model.njnt), _names(model, "body", model.nbody)
    nj, gb = model.njnt, model.geom_bodyid
    kind = {j: _JOINT_TYPES[int(model.jnt_type[j])] for j in range(nj)}
    dof = {j: int(model.jnt_dofadr[j]) for j in range(nj)}
    # the observation names of each joint's position (None: not observed) and velocity
    pos = {j: spec.state[model.jnt_qposadr[j] - excluded] if model.jnt_qposadr[j] >= excluded else None
           for j in range(nj)}
    vel = {j: spec.state[model.nq - excluded + dof[j]] for j in range(nj)}
    jnt_of_dof = {d: j for j, d in dof.items()}

    def ancestors(j: int) -> set[int]:
        out, d = set(), int(model.dof_parentid[dof[j]])
        while d >= 0:
            out.add(jnt_of_dof[d])
            d = int(model.dof_parentid[d])
        return out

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
    inertia = {j: {k for k in range(nj) if k not in tree[j] and C[dof[j], dof[k]] > threshold} for j in range(nj)}
    contact = {j: set() for j in range(nj)}
    contact_pairs: list[str] = []
    for g1 in range(model.ngeom):  # two moving bodies that can touch couple every joint that moves either
        for g2 in range(g1 + 1, model.ngeom):
            b1, b2 = int(gb[g1]), int(gb[g2])
            if b1 == b2 or 0 in (b1, b2) or model.body_parentid[b1] == b2 or model.body_parentid[b2] == b1:
                continue
            if _can_collide(model, g1, g2):
                both = moves[b1] | moves[b2]
                for j in both:
                    contact[j] |= both - tree[j] - inertia[j]
                contact_pairs.append(f"{bodies[b1]}-{bodies[b2]}")
    coupled = {j: tree[j] | inertia[j] | contact[j] for j in range(nj)}
    # does a joint's position enter the accelerations? a hinge's always; a slide's if limited or it moves
    # bodies that can touch something it does not move (translation invariance otherwise)
    matters: dict[int, str] = {}
    for j in range(nj):
        moved = {b for b in range(model.nbody) if j in moves[b]}
        if kind[j] == "hinge":
            matters[j] = "gravity and the configuration-dependent inertia"
        elif any(_can_collide(model, g1, g2) for g1 in range(model.ngeom) for g2 in range(model.ngeom)
                 if gb[g1] in moved and gb[g2] not in moved):
            matters[j] = "contacts of the bodies it moves"
        elif model.jnt_limited[j]:
            matters[j] = "its range limit"
    actuators: dict[int, list[str]] = {j: [] for j in range(nj)}
    for k in range(model.nu):
        if int(model.actuator_trntype[k]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise MoodError(f"{env_id}'s actuator {k} has no joint transmission: derive handles joint actuators only")
        actuators[int(model.actuator_trnid[k][0])].append(spec.action[k])

    integrator = {0: "semi-implicit Euler", 1: "RK4", 2: "implicit", 3: "implicitfast"}.get(
        int(model.opt.integrator), "the integrator")
    groups = [EdgeGroup(["Policy: the actions are chosen from the observed state (rule 1)."],
                        {a: list(spec.state) for a in spec.action})]
    for j in range(nj):
        cj = sorted(coupled[j])
        drive = [a for k in cj for a in actuators[k]]
        entering = [k for k in cj if pos[k] is not None and k in matters]
        par = [pos[k] for k in entering] + [vel[k] for k in cj] + drive
        reasons: dict[str, list[str]] = {}
        for k in entering:
            reasons.setdefault(matters[k], []).append(pos[k])
        body = int(model.jnt_bodyid[j])
        links = [f"tree: {_fmt([joints[k] for k in sorted(tree[j] - {j})])}"]
        if inertia[j]:
            links.append("inverse inertia > " + f"{threshold:g}: " + ", ".join(
                f"{joints[k]} ({C[dof[j], dof[k]]:.2f})" for k in sorted(inertia[j])))
        if contact[j]:
            links.append(f"contacts: {_fmt([joints[k] for k in sorted(contact[j])])}")
        text = (f"{joints[j]} ({kind[j]} on body {bodies[body]}, child of {bodies[int(model.body_parentid[body])]})"
                f" is coupled to other joints by the {'; '.join(links)}. Driven by {_fmt(drive)}. Positions that "
                f"enter its acceleration: {'; '.join(f'{_fmt(v)} ({r})' for r, v in reasons.items()) or 'none'}. "
                f"next_{vel[j]} <- those velocities, positions and actuators (rule 2).")
        group = {next_name(vel[j]): par}
        if pos[j] is not None:
            text += (f" next_{pos[j]} <- {pos[j]} and the same causes: the velocity changes within the step "
                     f"({frame_skip} substeps of {integrator}) (rule 3).")
            group = {next_name(pos[j]): [pos[j], *[p for p in par if p != pos[j]]], **group}
        groups.append(EdgeGroup(_wrap(text), group))
    terms = REWARD_TERMS[env_id]
    healthy = [spec.state[c["dims"][0]] for c in spec.termination if len(c["dims"]) == 1]
    rparents, why = [], []
    if terms.forward:
        root_x = [j for j in range(nj) if kind[j] == "slide" and model.body_parentid[model.jnt_bodyid[j]] == 0
                  and abs(model.jnt_axis[j][0]) > 0.99]
        if not root_x:
            raise MoodError(f"{env_id} has no root slide joint along x: derive cannot find the forward velocity")
        vx = vel[root_x[0]]
        rparents += [vx, next_name(vx)]
        why.append(f"forward velocity (the x displacement over the step / dt lies between {vx} and next_{vx})")
    if terms.control:
        rparents += list(spec.action)
        why.append("control cost (every action)")
    if healthy:
        rparents += [next_name(h) for h in healthy]
        why.append(f"healthy ranges of {', '.join(healthy)} (the alive bonus stops when one fails)")
    groups.append(EdgeGroup(_wrap(f"Reward: {'; '.join(why)} (rule 4)."), {REWARD: rparents}))

    parents = {c: tuple(ps) for g in groups for c, ps in g.parents.items()}
    graph = CausalGraph(state=spec.state, action=spec.action, parents=parents, env=env_id,
                        source=f"<derived {env_id}>")
    layout = (f"qpos[{excluded}:{model.nq}] then qvel[0:{model.nv}]"
              + (" (qpos[0], the x position, is not observed)" if excluded else ""))
    header = [f"Causal graph of {env_id} derived by `mood graph derive --threshold {threshold:g}` from the",
              f"compiled MuJoCo model (gymnasium {gymnasium.__version__}, mujoco {mujoco.__version__}). A starting "
              "point: edit it to", "encode what you know, then run `mood graph check`.", "",
              f"Observation layout: {layout}; dt = {frame_skip} x {model.opt.timestep:g} s."]
    for j in range(nj):
        where = f"qpos[{model.jnt_qposadr[j]}]" + (f" -> {pos[j]}" if pos[j] else " (not observed)")
        header.append(f"  {joints[j]:<18} {kind[j]:<6} body {bodies[model.jnt_bodyid[j]]:<12}"
                      f"{where}, qvel[{dof[j]}] -> {vel[j]}")
    for k in range(model.nu):
        header.append(f"  actuator {spec.action[k]:<14} drives {joints[int(model.actuator_trnid[k][0])]} "
                      f"(gear {model.actuator_gear[k][0]:g})")
    world = [bodies[b] for b in range(1, model.nbody) if any(
        _can_collide(model, g1, g2) for g1 in range(model.ngeom) for g2 in range(model.ngeom)
        if gb[g1] == b and gb[g2] == 0)]
    header += _wrap(f"Contacts between moving bodies: {_fmt(contact_pairs)}; with the world: {_fmt(world)} (a "
                    "contact with the world acts along the chain of joints that move the touching body, which the "
                    "tree already couples; two bodies touching the world at once close a loop through it, which "
                    "this rule leaves out).")
    header += ["", "Rules: (1) state -> action; (2) a next velocity <- the velocities, positions and actuators of",
               "the joints coupled to it (tree relatives, inverse-inertia coupling above the threshold, contacts);",
               "(3) a next position <- its position and the causes of its velocity; (4) reward <- forward",
               "velocity, actions (control cost), healthy next-state variables."]
    return DerivedGraph(graph, header, groups)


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
    lines += [f"env: {g.env}", f"description: Derived from the compiled MuJoCo model of {g.env}.",
              *_flow_list("state: ", list(g.state)), *_flow_list("action: ", list(g.action)), "parents:"]
    for group in derived.groups:
        lines += ["", *(f"  # {c}" for c in group.comment)]
        for child, ps in group.parents.items():
            lines += _flow_list(f"  {child}: ", ps)
    text = "\n".join(lines) + "\n"
    back = CausalGraph.from_dict(yaml.safe_load(text), source=g.source)
    if set(back.edges) != set(g.edges):
        raise MoodError(f"internal error: the YAML of {g.source} does not round-trip")
    return text


def write_derived(env_id: str, output: str | Path, threshold: float = DEFAULT_THRESHOLD) -> DerivedGraph:
    """Derive the graph of ``env_id`` and write its YAML atomically to ``output``."""
    output = Path(output)
    if output.is_dir():
        raise MoodError(f"output {output} is a folder: pass a file path with -o, e.g. graphs/my_robot.yaml")
    derived = derive_graph(env_id, threshold)
    text = derived_yaml(derived)
    with atomic_write(output) as tmp:
        tmp.write_text(text)
    return derived
