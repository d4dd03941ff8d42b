"""IQL, TD3+BC and CQL: their closed-form pieces against hand computations, and each trained from the data alone
through ``mood train-policy`` and evaluated by ``mood evaluate``; kill -9 and --resume give the same run."""

import csv
import math
import re

import pytest
import torch
from typer.testing import CliRunner

from mood_cli.agents.cql import conservative_gap, tanh_gaussian_log_prob
from mood_cli.agents.iql import expectile_loss
from mood_cli.agents.offline import Ensemble
from mood_cli.agents.td3bc import bc_actor_loss
from mood_cli.cli import app
from mood_cli.core.errors import MoodError
from mood_cli.stages.train_policy import TrainPolicyConfig, check_train_policy, run_train_policy

from .test_resume import kill_after_checkpoint, metrics

STATS = {"iql": ["q_loss", "v_loss", "actor_loss", "adv_mean", "weight_mean", "weight_max", "q_mean"],
         "td3bc": ["critic_loss", "actor_loss", "q_mean", "lambda", "bc_mse"],
         "cql": ["critic1_loss", "critic2_loss", "cql_term", "logsumexp_mean", "q_data_mean", "alpha", "entropy",
                 "actor_loss"]}
LABELS = {"iql": "IQL", "td3bc": "TD3+BC", "cql": "CQL"}


def test_expectile_loss_weights_the_positive_residuals_by_tau():
    u = torch.tensor([-2.0, 1.0, 3.0])
    assert expectile_loss(u, 0.7).item() == pytest.approx((0.3 * 4 + 0.7 * 1 + 0.7 * 9) / 3)
    assert expectile_loss(u, 0.5).item() == pytest.approx(0.5 * (4 + 1 + 9) / 3)  # tau 0.5: half the MSE
    # its minimiser over a constant v is the tau-expectile: above the mean for tau > 0.5
    x = torch.tensor([0.0, 0.0, 0.0, 10.0])
    v = torch.zeros((), requires_grad=True)
    opt = torch.optim.SGD([v], lr=0.1)
    for _ in range(500):
        opt.zero_grad()
        expectile_loss(x - v, 0.7).backward()
        opt.step()
    assert v.item() == pytest.approx(7 / 1.6, abs=1e-3)  # 0.7 (10 - v) = 0.3 x 3 v  ->  v = 7 / 1.6 (mean 2.5)


def test_td3bc_actor_loss_normalises_q_by_its_mean_magnitude():
    q = torch.tensor([1.0, -3.0], requires_grad=True)
    pi = torch.tensor([[0.5], [0.0]])
    a = torch.tensor([[0.0], [1.0]])
    loss, lam, bc = bc_actor_loss(q, pi, a, alpha=2.5)
    assert lam.item() == pytest.approx(2.5 / 2)  # alpha / mean |Q|
    assert bc.item() == pytest.approx((0.25 + 1.0) / 2)
    assert loss.item() == pytest.approx(-1.25 * (-1.0) + 0.625)
    loss.backward()
    assert torch.allclose(q.grad, torch.tensor([-1.25 / 2, -1.25 / 2]))  # no gradient through lambda


def test_cql_conservative_gap_is_the_importance_weighted_logsumexp_minus_q_data():
    q_sampled = torch.tensor([[1.0], [2.0], [0.5]])  # 3 sampled actions of one state
    log_q = torch.tensor([[-math.log(2.0)], [0.0], [-1.0]])  # a uniform density 1/2 and two policy densities
    q_data = torch.tensor([0.25])
    hand = math.log(math.exp(1 + math.log(2)) + math.exp(2) + math.exp(1.5)) - 0.25
    assert conservative_gap(q_sampled, log_q, q_data).item() == pytest.approx(hand, rel=1e-6)
    hand_t = 2 * math.log(math.exp((1 + math.log(2)) / 2) + math.exp(1) + math.exp(0.75)) - 0.25
    assert conservative_gap(q_sampled, log_q, q_data, temperature=2.0).item() == pytest.approx(hand_t, rel=1e-6)


def test_tanh_gaussian_log_prob_matches_torch_distributions():
    g = torch.Generator().manual_seed(0)
    mean, log_std = torch.randn(5, 2, generator=g), torch.randn(5, 2, generator=g) * 0.5
    eps = torch.randn(5, 2, generator=g)
    u = mean + log_std.exp() * eps
    dist = torch.distributions.TransformedDistribution(torch.distributions.Normal(mean, log_std.exp()),
                                                       torch.distributions.TanhTransform())
    assert torch.allclose(tanh_gaussian_log_prob(eps, log_std, u), dist.log_prob(torch.tanh(u)).sum(-1), atol=1e-4)


def test_the_ensemble_is_its_members_side_by_side():
    torch.manual_seed(0)
    ens = Ensemble(2, 3, 1, (8, 8))
    x = torch.randn(4, 3)
    out = ens(x)
    for k in range(2):
        h = x
        for j, (w, b) in enumerate(zip(ens.weights, ens.biases, strict=True)):
            h = h @ w[k] + b[k]
            h = torch.relu(h) if j < 2 else h
        assert torch.allclose(out[k], h, atol=1e-6)
    assert torch.equal(ens(x, members=1)[0], out[0])


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# small networks and batches keep each run to a second or two; CQL evaluates 3 x 10 sampled actions per state
SMALL = {"iql": ["--hidden", "32,32", "--batch-size", 64], "td3bc": ["--hidden", "32,32", "--batch-size", 64],
         "cql": ["--hidden", "32,32", "--batch-size", 32]}
runner = CliRunner()


def cli(*args):
    return runner.invoke(app, ["--threads", "1", *map(str, args)])


@pytest.mark.parametrize("algo", ["iql", "td3bc", "cql"])
def test_each_agent_trains_from_the_data_and_its_policy_evaluates_alone(algo, ip_data, tmp_path):
    out = tmp_path / f"{algo}.pt"
    res = cli("train-policy", "--algo", algo, "--data", ip_data, "--steps", 40, "--eval-every", 2,
              "--eval-episodes", 2, *SMALL[algo], "-q", "-o", out)
    assert res.exit_code == 0, res.output
    assert f"{LABELS[algo]} final real return" in res.output
    rows = _rows(tmp_path / algo / "metrics.csv")
    assert list(rows[0])[4:] == STATS[algo]
    assert [int(r["episodes"]) for r in rows] == [0, 2, 4]  # --steps 40: 4 episodes of 10 gradient steps
    assert all(math.isfinite(float(r[k])) for r in rows[1:] for k in STATS[algo])
    blob = torch.load(out, weights_only=True)  # plain tensors and numbers
    assert blob["method"] == LABELS[algo] and blob["algo"] == algo
    assert blob["policy_config"]["squash"] is True and blob["provenance"]["config"]["episodes"] == 4
    ev = cli("evaluate", out, "--episodes", 2)
    assert ev.exit_code == 0 and "InvertedPendulum-v5: return" in ev.output, ev.output


def test_td3bc_resumes_after_kill_to_the_same_result(ip_data, tmp_path):
    """The actor's delayed steps, the target networks, the optimisers and the noise generator all resume."""
    opts = {"algo": "td3bc", "data": str(ip_data), "steps": 1000, "eval_every": 10, "eval_episodes": 2,
            "hidden": (16, 16), "batch_size": 32, "policy_delay": 3, "quiet": True, "device": "cpu"}
    run_train_policy(TrainPolicyConfig(str(tmp_path / "full.pt"), **opts))
    out = tmp_path / "cut.pt"
    args = ["train-policy", "--algo", "td3bc", "--data", ip_data, "--steps", 1000, "--eval-every", 10,
            "--eval-episodes", 2, "--hidden", "16,16", "--batch-size", 32, "--policy-delay", 3, "-q", "--device",
            "cpu", "-o", out]
    assert kill_after_checkpoint(args, tmp_path / "cut"), "finished before it could be killed"
    assert not out.exists()
    run_train_policy(TrainPolicyConfig(str(out), resume=True, **opts))
    a = torch.load(tmp_path / "full.pt", weights_only=True)["policy_state"]
    b = torch.load(out, weights_only=True)["policy_state"]
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert metrics(tmp_path / "full" / "metrics.csv") == metrics(tmp_path / "cut" / "metrics.csv")
    assert "resumed after" in (tmp_path / "cut" / "log.txt").read_text()


def test_a_run_without_data_is_one_error_line(tmp_path):
    out = tmp_path / "p.pt"
    res = cli("train-policy", "--algo", "iql", "-o", out)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1, res.output
    assert lines[0].startswith("error: --algo iql learns from the data alone: give --data") and not out.exists()


@pytest.mark.parametrize("opts, needle", [
    ({"algo": "cql", "env": "InvertedPendulum-v5", "data": None}, "--algo cql learns from the data alone"),
    ({"algo": "td3bc", "steps": 15}, "--steps 15 must be a positive multiple of --steps-per-episode 10"),
    ({"algo": "td3bc", "expectile": 0.8}, "--expectile applies to --algo iql only"),
    ({"algo": "iql", "cql_weight": 1.0}, "--cql-weight applies to --algo cql only"),
    ({"algo": "ppo", "env": "InvertedPendulum-v5", "data": None, "steps": 100},
     "--steps applies to --algo optidice or"),
])
def test_bad_input_is_refused_before_anything_runs(opts, needle, tmp_path):
    cfg = TrainPolicyConfig(str(tmp_path / "p.pt"), **{"data": "d.h5", **opts})
    with pytest.raises(MoodError, match=re.escape(needle)):
        check_train_policy(cfg)


def test_seeds_train_one_run_per_seed_each_as_its_own_seed(ip_data, tmp_path):
    from mood_cli.stages.train_seeds import run_train_seeds

    opts = {"algo": "iql", "data": str(ip_data), "steps": 20, "eval_every": 2, "eval_episodes": 2, "hidden": (16, 16),
            "batch_size": 32, "quiet": True, "device": "cpu"}
    res = run_train_seeds(TrainPolicyConfig(str(tmp_path / "iql.pt"), seeds=(0, 1), **opts))
    alone = run_train_policy(TrainPolicyConfig(str(tmp_path / "one.pt"), seed=1, **opts))
    assert [r.output.name for r in res] == ["seed0.pt", "seed1.pt"] and res[1].final_return == alone.final_return
    a = torch.load(tmp_path / "iql" / "seed1.pt", weights_only=True)["policy_state"]
    b = torch.load(tmp_path / "one.pt", weights_only=True)["policy_state"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_steps_give_any_data_only_agent_its_episodes():
    from mood_cli.stages.train_policy import resolve_budget

    cfg = TrainPolicyConfig("p.pt", algo="optidice", data="d.h5", steps=300)
    assert resolve_budget(cfg).episodes == 30  # 10 gradient steps an episode
    assert resolve_budget(TrainPolicyConfig("p.pt", algo="cql", data="d.h5", steps=300, steps_per_episode=5)).episodes \
        == 60
    assert resolve_budget(TrainPolicyConfig("p.pt", algo="iql", data="d.h5")).episodes == 5000  # --episodes' default
