"""Counterfactual and interventional queries: the identity, exact non-descendants, the abducted noise kept,
the simulator's restoration, the CLI's output and its bad inputs (tiny budgets on real envs)."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from mood_cli.agents.policy import GaussianPolicy
from mood_cli.cli.app import app
from mood_cli.core.artifacts import load_checkpoint, save_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import load_dataset, save_dataset
from mood_cli.envs.grid import GRID_ID
from mood_cli.envs.real import env_facts, make_env
from mood_cli.envs.restore import Simulator, check_restoration
from mood_cli.graphs.format import load_graph
from mood_cli.models.counterfactual import block_log_prob, counterfactual_tuple
from mood_cli.models.worlds import world_from_checkpoint

ROOT = Path(__file__).resolve().parents[1]
IP_GRAPH = ROOT / "graphs" / "inverted_pendulum.yaml"
runner = CliRunner()


@pytest.fixture(scope="module")
def factual(ip_world, ip_data):
    """The fitted IP world and 300 factual tuples of its data."""
    world = world_from_checkpoint(load_checkpoint(ip_world, "world")).eval()
    x = torch.as_tensor(load_dataset(ip_data).tuples()[:300])
    return world, x


def graph_descendants(names: list[str], edges: list[tuple[str, str]], start: str) -> set[str]:
    """Descendants of ``start`` by a walk over the graph file's edges (independent of the library's own)."""
    out, frontier = set(), {start}
    while frontier:
        nxt = {c for p, c in edges if p in frontier} - out
        out |= nxt
        frontier = nxt
    return out


def test_identity_intervention_reproduces_the_factual_tuple(factual):
    world, x = factual
    n, m = world.obs_dim, world.act_dim
    x_cf, log_p = world.counterfactual_tuple(x, {n + j: x[:, n + j] for j in range(m)})
    err = (world.flow.standardize(x_cf) - world.flow.standardize(x)).abs().max().item()
    assert err < 1e-4
    assert torch.allclose(log_p, world.flow.log_prob(x), atol=1e-3)


def test_action_intervention_keeps_the_state_exactly_and_the_abducted_noise(factual):
    world, x = factual
    n, m = world.obs_dim, world.act_dim
    a_star = torch.rand(len(x), generator=torch.Generator().manual_seed(0)) * 6 - 3
    x_cf, _ = world.counterfactual_tuple(x, {n: a_star})
    assert torch.equal(x_cf[:, :n], x[:, :n])  # s is no descendant of a: bit for bit
    assert torch.equal(x_cf[:, n], a_star)
    assert (x_cf[:, n + m:] - x[:, n + m:]).abs().max() > 1e-3  # the descendants did move
    # the defining property: every variable that is not intervened keeps its abducted noise u = F(x)
    u, u_cf = world.flow.encode(x), world.flow.encode(x_cf)
    keep = [i for i in range(x.shape[1]) if i != n]
    assert (u_cf[:, keep] - u[:, keep]).abs().max().item() < 1e-3
    s2, r, _ = world.counterfactual(x[:, :n], x[:, n:n + m], x[:, n + m:2 * n + m], x[:, -1], {n: a_star})
    assert torch.equal(s2, x_cf[:, n + m:2 * n + m]) and torch.equal(r, x_cf[:, -1])


@pytest.mark.parametrize("name", ["cart_x", "pole_angle", "cart_vel", "pole_angvel", "next_pole_angle"])
def test_state_intervention_leaves_every_non_descendant_unchanged(factual, name):
    world, x = factual
    graph = load_graph(IP_GRAPH)
    names = graph.variables
    i = names.index(name)
    desc = graph_descendants(names, graph.edges, name)
    x_cf, _ = world.counterfactual_tuple(x, {i: x[:, i] + 0.05})
    for j, other in enumerate(names):
        if other not in desc:
            want = x[:, j] + 0.05 if j == i else x[:, j]
            assert torch.equal(x_cf[:, j], want), other
    moved = [names[j] for j in range(len(names)) if names[j] in desc and (x_cf[:, j] - x[:, j]).abs().max() > 1e-4]
    assert moved, f"no descendant of {name} changed"


def test_mediator_between_two_clamped_variables(factual):
    """do(force, next_pole_angle): next_pole_angle sits between the force and the reward; both stay fixed and
    the other descendants keep their noise."""
    world, x = factual
    names = load_graph(IP_GRAPH).variables
    f, angle = names.index("force"), names.index("next_pole_angle")
    do = {f: torch.zeros(len(x)), angle: x[:, angle] * 0.5}
    x_cf, _ = world.counterfactual_tuple(x, do)
    assert torch.equal(x_cf[:, f], do[f]) and torch.equal(x_cf[:, angle], do[angle])
    u, u_cf = world.flow.encode(x), world.flow.encode(x_cf)
    keep = [i for i in range(len(names)) if i not in do]
    assert (u_cf[:, keep] - u[:, keep]).abs().max().item() < 1e-3


def test_flow_without_graph_uses_the_complete_order(ip_data, tmp_path):
    from mood_cli.models.flows import TupleFlow

    x = torch.as_tensor(load_dataset(ip_data).tuples()[:200])
    flow = TupleFlow(x.shape[1], None, transforms=2, hidden=(16,), mean=x.mean(0), std=x.std(0)).eval()
    x_id, _ = counterfactual_tuple(flow, x, {4: x[:, 4]})
    assert (flow.standardize(x_id) - flow.standardize(x)).abs().max().item() < 1e-4
    x_cf, _ = counterfactual_tuple(flow, x, {4: torch.zeros(len(x))})
    assert torch.equal(x_cf[:, :4], x[:, :4])


def test_block_log_prob_is_a_factor_of_the_tuple_density(factual):
    world, x = factual
    D = x.shape[1]
    assert torch.allclose(block_log_prob(world.flow, x, D), world.flow.log_prob(x), atol=1e-3)
    lp_sa = block_log_prob(world.flow, x, 5)
    x2 = x.clone()
    x2[:, 5:] = torch.randn_like(x2[:, 5:])  # s' and r do not enter the factor of (s, a)
    assert torch.allclose(block_log_prob(world.flow, x2, 5), lp_sa, atol=1e-5)


def test_restored_inverted_pendulum_reproduces_the_factual_next_state(ip_data):
    data = load_dataset(ip_data)
    sim = Simulator("InvertedPendulum-v5")
    nxt, rew, ok = sim.step(data.observations, data.actions)
    assert ok.all()
    assert np.abs(nxt - data.next_observations).max() <= 1e-6 * max(1.0, np.abs(data.next_observations).max())
    assert np.array_equal(rew, data.rewards)
    good, err = check_restoration(sim, data.observations, data.actions, data.next_observations, data.rewards)
    assert good.all() and err.max() <= 1e-6
    shifted = data.next_observations + 1e-3  # a wrong record is caught
    assert not check_restoration(sim, data.observations, data.actions, shifted, data.rewards)[0].any()


def test_any_env_observing_qpos_and_qvel_is_restored_and_others_are_refused():
    """Swimmer-v5 observes (qpos[2:], qvel): the layout is found from the model, not from a table."""
    env = make_env("Swimmer-v5")
    obs, _ = env.reset(seed=3)
    env.action_space.seed(3)
    rows = []
    for _ in range(40):
        a = env.action_space.sample()
        nxt, r, *_ = env.step(a)
        rows.append((obs, a, nxt, r))
        obs = nxt
    s, a, s2, r = (np.array(c, dtype=np.float64) for c in zip(*rows, strict=True))
    sim = Simulator("Swimmer-v5")
    assert sim.layout.skip == 2 and sim.layout.velocity_clip is None
    good, err = check_restoration(sim, s, a, s2, r)
    assert good.all(), err.max()
    with pytest.raises(MoodError, match="cannot restore the simulator state of Reacher-v5"):
        Simulator("Reacher-v5")  # its observation holds sines and cosines of the joint angles


def test_clipped_hopper_velocity_is_flagged():
    sim = Simulator("Hopper-v5")
    s = np.zeros((2, 11))
    s[:, 0] = 1.25
    s[1, 7] = 10.0  # the observation's clip: the true velocity is unknown
    _, _, ok = sim.step(s, np.zeros((2, 3)))
    assert ok.tolist() == [True, False]


def test_cli_truth_and_support(ip_world, ip_data, tmp_path):
    out, js = tmp_path / "cf.h5", tmp_path / "cf.json"
    res = runner.invoke(app, ["counterfactual", str(ip_world), str(ip_data), "--truth", "--rows", "200",
                              "--actions", "random", "-o", str(out), "--json", str(js)])
    assert res.exit_code == 0, res.output
    sm = json.loads(js.read_text())
    assert sm["restore"]["failed"] == 0 and sm["restore"]["max_error_restored"] <= 1e-6
    assert set(sm["errors"]) == {"all", "in_support", "out_of_support"}
    with h5py.File(out, "r") as f:
        assert f["cf_next_observations"].shape == (200, 4) and f["in_support"].shape == (200,)
        assert np.array_equal(f["cf_observations"][()], f["observations"][()])
        assert np.abs(f["do_actions"][()]).max() <= 3
        assert "provenance" in f.attrs
    ident = tmp_path / "id.h5"
    res = runner.invoke(app, ["counterfactual", str(ip_world), str(ip_data), "--truth", "--rows", "200",
                              "-o", str(ident), "--do", "pole_angle=0.01"])
    assert res.exit_code == 0, res.output
    with h5py.File(ident, "r") as f:
        assert np.allclose(f["cf_observations"][:, 1], 0.01) and np.array_equal(f["cf_actions"][()],
                                                                                 f["actions"][()])


def test_cli_interventional_on_an_mlp_world(ip_data, tmp_path):
    from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper

    mlp = tmp_path / "mlp.pt"
    run_fit_mapper(FitMapperConfig(str(ip_data), str(mlp), kind="mlp", epochs=1, hidden=(16,), quiet=True))
    out = tmp_path / "mlp.h5"
    res = runner.invoke(app, ["counterfactual", str(mlp), str(ip_data), "--query", "interventional", "--actions",
                              "shuffled", "--rows", "50", "--truth", "-o", str(out)])
    assert res.exit_code == 0, res.output
    with h5py.File(out, "r") as f:
        assert not np.array_equal(f["do_actions"][()], f["actions"][()])
        assert "in_support" not in f  # no causal flow to say so, and none given with --support
    res = runner.invoke(app, ["counterfactual", str(mlp), str(ip_data), "-o", str(tmp_path / "no.h5")])
    assert res.exit_code == 2 and "cannot answer counterfactual" in res.output
    assert not (tmp_path / "no.h5").exists()


@pytest.fixture(scope="module")
def bad_inputs(tmp_path_factory, ip_data):
    """A Hopper data set, an IP data set with an extra state column, a Hopper policy, a grid world."""
    from mood_cli.stages.collect import CollectConfig, run_collect
    from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow
    from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper

    d = tmp_path_factory.mktemp("bad")
    run_collect(CollectConfig(env="Hopper-v5", episodes=5, output=str(d / "hopper.h5"), quiet=True))
    ip = load_dataset(ip_data)
    ip.observations = np.concatenate([ip.observations, ip.observations[:, :1]], 1)
    ip.next_observations = np.concatenate([ip.next_observations, ip.next_observations[:, :1]], 1)
    save_dataset(ip, d / "wide.h5")
    facts = env_facts("Hopper-v5")
    policy = GaussianPolicy(11, 3, facts["action_low"], facts["action_high"])
    save_checkpoint(d / "hopper_policy.pt", "policy", {**policy.to_checkpoint(), "env_id": "Hopper-v5"})
    run_collect(CollectConfig(GRID_ID, 1, str(d / "grid.h5"), exhaustive=True, quiet=True))
    run_fit_flow(FitFlowConfig(str(d / "grid.h5"), str(d / "gflow.pt"), str(ROOT / "graphs" / "grid.yaml"),
                               epochs=1, transforms=2, hidden=(16,), quiet=True))
    run_fit_mapper(FitMapperConfig(str(d / "grid.h5"), str(d / "grid.pt"), flow=str(d / "gflow.pt"), epochs=1,
                                   hidden=(16,), quiet=True))
    return d


@pytest.mark.parametrize("case, args, needle", [
    ("unknown name", ["--do", "pole_tilt=0.1"], "no variable of that name"),
    ("out of bounds", ["--do", "force=5"], "outside the action bounds [-3, 3]"),
    ("next state interventional", ["--query", "interventional", "--do", "next_cart_x=0"],
     "sets state and action variables only"),
    ("other env data", ["DATA=hopper.h5"], "collected on Hopper-v5"),
    ("other dimension", ["DATA=wide.h5"], "5/1 state/action dimensions"),
    ("policy of another env", ["--actions", "POLICY"], "acts on Hopper-v5"),
    ("unknown action source", ["--actions", "sideways"], "is not one of data, random"),
    ("truth on the grid", ["WORLD=grid.pt", "DATA=grid.h5", "--truth"], "cannot restore the simulator state"),
    ("--env of another env", ["--env", "Hopper-v5"], "but --env says Hopper-v5"),
    ("--env-module that does not import", ["--env-module", "no_such_module_xyz"], "could not import module"),
    ("--do without a value", ["--do", "pole_angle"], "must be NAME=VALUE with a number VALUE"),
])
def test_cli_bad_input(ip_world, ip_data, bad_inputs, tmp_path, case, args, needle):
    world, data = str(ip_world), str(ip_data)
    rest = []
    for a in args:
        if a.startswith("DATA="):
            data = str(bad_inputs / a[5:])
        elif a.startswith("WORLD="):
            world = str(bad_inputs / a[6:])
        else:
            rest.append(str(bad_inputs / "hopper_policy.pt") if a == "POLICY" else a)
    out, js = tmp_path / "out.h5", tmp_path / "out.json"
    res = runner.invoke(app, ["counterfactual", world, data, *rest, "-o", str(out), "--json", str(js)])
    assert res.exit_code == 2, (case, res.output)
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:") and needle in lines[0], (case, res.output)
    assert not out.exists() and not js.exists()


def test_grid_counterfactual_heatmaps(bad_inputs, tmp_path):
    out = tmp_path / "gcf"
    res = runner.invoke(app, ["grid-counterfactual", str(bad_inputs / "grid.pt"), str(bad_inputs / "grid.h5"),
                              "-o", str(out)])
    assert res.exit_code == 0, res.output
    assert (out / "grid_counterfactual.png").stat().st_size > 10_000
    rows = (out / "grid_counterfactual.csv").read_text().splitlines()
    assert rows[0].startswith("answer,seen,unseen") and len(rows) == 3
    res = runner.invoke(app, ["grid-counterfactual", str(bad_inputs / "grid.pt"), str(bad_inputs / "hopper.h5"),
                              "-o", str(tmp_path / "x")])
    assert res.exit_code == 2 and not (tmp_path / "x").exists()
