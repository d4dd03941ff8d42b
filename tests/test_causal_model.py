"""The flow's design: pass-through of u_s, u_a with and without a graph, the s' - s target inside the flow,
the factors of log p, the OOD cut as eq. (8) states it, the MLP's targets, and their bad inputs."""

import csv

import pytest
import torch

from mood_cli.core.artifacts import load_checkpoint, save_checkpoint
from mood_cli.models.flows import TupleFlow
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.models.worlds.flow import factor_sums, perturbed
from mood_cli.models.worlds.model_env import ModelEnv
from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow
from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper
from mood_cli.stages.train_policy import TrainPolicyConfig, run_train_policy

from .conftest import IP_GRAPH
from .test_hostile import check

N, M = 4, 1  # InvertedPendulum-v5: 4 state and 1 action dimensions


@pytest.fixture(scope="module")
def flows(ip_data, tmp_path_factory):
    """Flows fitted for 2 epochs: graph / complete DAG / alternating order, targets delta and next."""
    d = tmp_path_factory.mktemp("flows")
    specs = {"crl-delta": (str(IP_GRAPH), "delta", None), "crl-next": (str(IP_GRAPH), "next", None),
             "rl-delta": (None, "delta", None), "rl-next": (None, "next", None),
             "alt-next": (None, "next", "alternating")}
    out = {}
    for name, (graph, target, order) in specs.items():
        out[name] = d / f"{name}.pt"
        run_fit_flow(FitFlowConfig(str(ip_data), str(out[name]), graph, epochs=2, hidden=(16, 16), quiet=True,
                                   target=target, order=order))
    return out


@pytest.fixture(scope="module")
def flow_worlds(ip_data, flows, tmp_path_factory):
    d = tmp_path_factory.mktemp("flow_worlds")
    out = {}
    for name in ("crl-delta", "rl-delta", "alt-next"):
        out[name] = d / f"world-{name}.pt"
        run_fit_mapper(FitMapperConfig(str(ip_data), str(out[name]), str(flows[name]), epochs=2, hidden=(32, 32),
                                       quiet=True))
    return out


def _tuples(ip_data):
    from mood_cli.data.datasets import load_dataset
    return torch.as_tensor(load_dataset(ip_data).tuples()[:256])


@pytest.mark.parametrize("name", ["crl-delta", "crl-next", "rl-delta", "rl-next"])
def test_base_coordinates_of_s_and_a_pass_through_with_and_without_a_graph(flows, ip_data, name):
    flow = TupleFlow.from_checkpoint(load_checkpoint(flows[name], "flow")).eval()
    x = _tuples(ip_data)
    with torch.no_grad():
        u, u_tilde = flow.encode(x), flow.encode(perturbed(x[:, :N], x[:, N:N + M]))
    assert torch.equal(u[:, :N + M], u_tilde[:, :N + M])
    assert not torch.allclose(u[:, N + M:], u_tilde[:, N + M:])  # the s', r coordinates do depend on s', r


def test_the_alternating_ablation_does_not_pass_through(flows, ip_data):
    flow = TupleFlow.from_checkpoint(load_checkpoint(flows["alt-next"], "flow")).eval()
    x = _tuples(ip_data)
    with torch.no_grad():
        u, u_tilde = flow.encode(x), flow.encode(perturbed(x[:, :N], x[:, N:N + M]))
    assert not torch.allclose(u[:, :N + M], u_tilde[:, :N + M])


def test_no_graph_worlds_use_the_pass_through_mapper_and_are_labelled_mood_rl(flow_worlds):
    from mood_cli.stages.train_policy import method_label
    rl, alt, crl = (load_checkpoint(flow_worlds[k], "world") for k in ("rl-delta", "alt-next", "crl-delta"))
    assert rl["mapper_config"]["outputs"] == list(range(N + M, 2 * N + M + 1)) and rl["order"] == "complete"
    assert alt["mapper_config"]["outputs"] == list(range(2 * N + M + 1)) and alt["order"] == "alternating"
    assert [method_label(b, "ppo") for b in (crl, rl, alt)] == ["MOOD-CRL", "MOOD-RL", "MOOD-RL"]
    assert set(rl["logp_thresholds"]) == {"tuple", "transition"} and "transition" not in alt["logp_thresholds"]


def test_the_delta_target_shears_inside_the_flow_with_a_unit_jacobian(flows, ip_data):
    blob = load_checkpoint(flows["crl-delta"], "flow")
    flow = TupleFlow.from_checkpoint(blob).eval()
    assert flow.target == "delta" and blob["flow_config"]["target"] == "delta"
    x = _tuples(ip_data)
    with torch.no_grad():
        y = flow.shear(x)
        assert torch.allclose(y[:, N + M:2 * N + M], x[:, N + M:2 * N + M] - x[:, :N])
        assert torch.allclose(flow.unshear(y), x, atol=1e-6)
        assert torch.allclose(flow.decode(flow.encode(x)), x, atol=1e-3)
        z = (y - flow.mean) / flow.std  # the density of the sheared variables is the data's: no Jacobian term
        assert torch.allclose(flow.log_prob(x), flow.log_prob_standardized(z) - flow.std.log().sum(), atol=1e-5)
        # the perturbed tuple (s, a, s, 0) is (s, a, 0, 0) inside
        inside = flow.shear(perturbed(x[:, :N], x[:, N:N + M]))
        assert torch.equal(inside[:, N + M:], torch.zeros_like(inside[:, N + M:]))
        # the statistics are those of the sheared training tuples: s' - s is centred near 0 with a small spread
        assert (flow.std[N + M:2 * N + M] < flow.std[:N]).all()


@pytest.mark.parametrize("name", ["crl-delta", "rl-next"])
def test_log_prob_parts_sum_to_log_prob_and_the_state_action_factor_ignores_s_next(flows, ip_data, name):
    flow = TupleFlow.from_checkpoint(load_checkpoint(flows[name], "flow")).eval()
    x = _tuples(ip_data)
    with torch.no_grad():
        parts = flow.log_prob_parts(x)
        assert torch.allclose(parts.sum(-1), flow.log_prob(x), atol=1e-4)
        f, f_tilde = (factor_sums(flow.log_prob_parts(t), N, M)
                      for t in (x, perturbed(x[:, :N], x[:, N:N + M])))
    assert torch.equal(f[:, :2], f_tilde[:, :2])  # log p(s) and log p(a | s) do not see s', r
    assert not torch.allclose(f[:, 2], f_tilde[:, 2])


def test_the_world_s_factors_are_its_tuple_density(flow_worlds, ip_data):
    world = world_from_checkpoint(load_checkpoint(flow_worlds["crl-delta"], "world")).eval()
    x = _tuples(ip_data)
    with torch.no_grad():
        s2, r, log_p, factors = world.predict_factors(x[:, :N], x[:, N:N + M])
        x_hat = torch.cat([x[:, :N + M], s2, r[:, None]], dim=1)
        assert torch.allclose(factors.sum(1), log_p, atol=1e-4)
        assert torch.allclose(log_p, world.flow.log_prob(x_hat), atol=1e-3)


def test_checkpoints_without_a_target_load_as_next_for_flows_and_delta_for_mlps(flows, ip_data, tmp_path):
    blob = load_checkpoint(flows["crl-next"], "flow")
    for k in ("target", "obs_dim"):
        del blob["flow_config"][k]
    old = TupleFlow.from_checkpoint(blob)
    assert old.target == "next"
    x = _tuples(ip_data)
    new = TupleFlow.from_checkpoint(load_checkpoint(flows["crl-next"], "flow"))
    with torch.no_grad():
        assert torch.equal(old.log_prob(x), new.log_prob(x))
    mlp = tmp_path / "mlp.pt"
    run_fit_mapper(FitMapperConfig(str(ip_data), str(mlp), kind="mlp", epochs=1, hidden=(16,), quiet=True))
    blob = load_checkpoint(mlp, "world")
    assert blob["mlp_config"]["target"] == "delta"
    del blob["mlp_config"]["target"]
    save_checkpoint(tmp_path / "old.pt", "world", blob)
    assert world_from_checkpoint(load_checkpoint(tmp_path / "old.pt", "world")).target == "delta"


def test_mlp_next_regresses_s_next_itself(ip_data, tmp_path):
    out = tmp_path / "next.pt"
    run_fit_mapper(FitMapperConfig(str(ip_data), str(out), kind="mlp", target="next", epochs=1, hidden=(16,),
                                   quiet=True))
    world = world_from_checkpoint(load_checkpoint(out, "world")).eval()
    x = _tuples(ip_data)
    with torch.no_grad():
        raw = world.standardized_output(x[:, :N], x[:, N:N + M]) * world.out_std + world.out_mean
        s2, r, _ = world.predict(x[:, :N], x[:, N:N + M])
    assert world.target == "next" and torch.allclose(s2, raw[:, :-1]) and torch.allclose(r, raw[:, -1])
    # its output statistics are those of s' (spread like s), not of s' - s
    assert torch.allclose(world.out_mean[:N], x[:, N + M:2 * N + M].mean(0), atol=0.5)


@pytest.mark.parametrize("cut", ["terminal", "bootstrap"])
def test_an_ood_step_ends_the_episode_as_eq_8_states_or_bootstraps(flow_worlds, ip_data, cut):
    blob = load_checkpoint(flow_worlds["crl-delta"], "world")
    world = world_from_checkpoint(blob)
    world.box = None  # the log-p cut alone: a 2-epoch world's prediction may leave its support box
    env = ModelEnv(world, blob["start_states"], threshold=float("inf"), cut=cut,
                   factor_thresholds=blob["factor_thresholds"])
    s = env.reset(8, seed=0)
    a = torch.zeros(8, M)
    with torch.no_grad():
        nxt, r, _, _ = world.predict_factors(s, a)
    res = env.step(torch.arange(8), a)
    assert res.ood.all()
    if cut == "terminal":  # no reward for the rejected step, no state to bootstrap from
        assert res.terminated.all() and not res.truncated.any() and (res.reward == 0).all()
    else:
        assert res.truncated.all() and torch.allclose(res.reward, r) and torch.allclose(res.obs, nxt)
    assert env.cut_counts["cuts"] == 8
    assert env.cut_counts["unusable"] == 0  # cut by log p < c alone: the predictions were finite and no box
    assert sum(env.cut_counts[k] for k in ("state", "action", "transition")) <= 3 * 8


def test_policy_metrics_split_the_cuts_by_factor_and_the_transition_score_uses_its_own_c(flow_worlds, tmp_path):
    import yaml
    world = flow_worlds["crl-delta"]
    blob = load_checkpoint(world, "world")
    out = tmp_path / "p.pt"
    run_train_policy(TrainPolicyConfig(str(out), world=str(world), algo="reinforce", episodes=4, batch_episodes=2,
                                       eval_every=2, eval_episodes=1, max_steps=20, quiet=True,
                                       ood_score="transition"))
    rows = list(csv.DictReader((tmp_path / "p" / "metrics.csv").read_text().splitlines()))
    assert {"cut_unusable", "cut_state", "cut_action", "cut_transition", "truncation_rate"} <= set(rows[0])
    assert all(float(r["cut_transition"]) >= 0 for r in rows[1:])
    cfg = yaml.safe_load((tmp_path / "p" / "config.yaml").read_text())
    assert cfg["logp_threshold_used"] == pytest.approx(blob["logp_thresholds"]["transition"])
    assert cfg["logp_threshold_used"] != pytest.approx(blob["logp_threshold"])


def test_bad_inputs_of_the_new_options(ip_data, flow_worlds, tmp_path):
    pt = tmp_path / "x.pt"
    check(["fit-flow", str(ip_data), "--graph", str(IP_GRAPH), "--target", "absolute", "-o", str(pt)],
          "unknown --target", pt)
    check(["fit-flow", str(ip_data), "--graph", str(IP_GRAPH), "--order", "alternating", "-o", str(pt)],
          "--no-graph", pt)
    check(["fit-flow", str(ip_data), "--no-graph", "--order", "random", "-o", str(pt)], "--order", pt)
    check(["fit-mapper", str(ip_data), "--kind", "mopo", "--target", "next", "-o", str(pt)], "--kind mlp", pt)
    check(["fit-mapper", str(ip_data), "--kind", "mlp", "--target", "absolute", "-o", str(pt)], "--kind mlp", pt)
    world = str(flow_worlds["crl-delta"])
    check(["train-policy", "--env", "InvertedPendulum-v5", "--ood-cut", "terminal", "-o", str(pt)], "world model", pt)
    check(["train-policy", "--world", world, "--ood-cut", "never", "-o", str(pt)], "unknown --ood-cut", pt)
    check(["train-policy", "--world", world, "--ood-score", "state", "-o", str(pt)], "unknown --ood-score", pt)
    check(["train-policy", "--world", world, "--ood-cut", "bootstrap", "--ood-terminal", "-o", str(pt)],
          "contradicts", pt)
    check(["train-policy", "--world", str(flow_worlds["alt-next"]), "--ood-score", "transition", "-o", str(pt)],
          "separates into factors", pt)


def test_grid_revealable_pairs_succeed_into_cells_the_seen_split_shows(tmp_path):
    import numpy as np

    from mood_cli.data.datasets import load_dataset
    from mood_cli.envs.grid import OBSTACLES, SIZE, state_index
    from mood_cli.stages.collect import CollectConfig, run_collect
    from mood_cli.stages.grid_errors import grid_pairs, revealable_pairs

    out = tmp_path / "all.h5"
    run_collect(CollectConfig(env="mood/Grid15x15-v0", episodes=1, output=str(out), seed=0, quiet=True,
                              exhaustive=True))
    data = load_dataset(out)
    reveal = revealable_pairs(data)
    cells, moves = grid_pairs(data)
    nxt = state_index(data.next_observations)
    picked = reveal[cells, moves]
    assert picked.sum() > 0
    assert (cells[picked] < 45).all() and (nxt[picked] != cells[picked]).all()
    assert (nxt[picked] // SIZE >= 2).all()  # rows 0-1 are never reached by a seen transition
    assert not set(nxt[picked].tolist()) & OBSTACLES
    # every unseen successful move into row 3 (a seen state) is revealable
    into_row3 = (cells < 45) & (nxt // SIZE == 3)
    assert picked[into_row3].all() and np.isin(nxt[into_row3], cells[cells >= 45]).all()
