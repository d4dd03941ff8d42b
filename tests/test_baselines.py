"""Every world kind behind the one interface, as a gymnasium env, and every algorithm in every world."""

import csv
import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import mood_cli  # noqa: F401  (registers mood/World-v0)
from mood_cli.agents.optidice import soft_chi2_conjugate
from mood_cli.agents.ppo import gae
from mood_cli.core.artifacts import load_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.envs.rollouts import rollout
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.models.worlds.model_env import ModelEnv
from mood_cli.stages.collect import CollectConfig, run_collect
from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow
from mood_cli.stages.fit_mapper import FitMapperConfig, format_errors, run_fit_mapper
from mood_cli.stages.train_policy import TrainPolicyConfig, run_train_policy

from .conftest import ROOT

KINDS = ("causal", "dense", "mlp", "mopo")
GRAPHS = {"InvertedPendulum-v5": ROOT / "graphs" / "inverted_pendulum.yaml",
          "Hopper-v5": ROOT / "graphs" / "hopper.yaml"}


def fit_world(data, out_dir, kind: str):
    out = out_dir / f"world_{kind}.pt"
    if kind in ("causal", "dense"):
        env = "Hopper-v5" if "hopper" in str(data) else "InvertedPendulum-v5"
        flow = out_dir / f"flow_{kind}.pt"
        run_fit_flow(FitFlowConfig(str(data), str(flow), str(GRAPHS[env]) if kind == "causal" else None,
                                   epochs=1, hidden=(16, 16), quiet=True))
        run_fit_mapper(FitMapperConfig(str(data), str(out), str(flow), epochs=1, hidden=(32, 32), quiet=True))
    else:
        small = {"hidden": (32, 32)} if kind == "mlp" else {}  # MOPO's architecture is --mopo-arch's
        run_fit_mapper(FitMapperConfig(str(data), str(out), kind=kind, epochs=2, quiet=True, **small))
    return out


@pytest.fixture(scope="module")
def worlds(ip_data, tmp_path_factory):
    d = tmp_path_factory.mktemp("worlds")
    return {k: fit_world(ip_data, d, k) for k in KINDS}


@pytest.mark.parametrize("kind", KINDS)
def test_world_interface(worlds, kind):
    blob = load_checkpoint(worlds[kind], "world")
    world = world_from_checkpoint(blob)  # rebuilds from the checkpoint alone
    s, a = blob["start_states"][:7], torch.rand(7, 1) * 6 - 3
    world.generator = torch.Generator().manual_seed(0)
    nxt, r, done, logp = world.step(s, a)
    assert nxt.shape == (7, 4) and r.shape == (7,) and done.shape == (7,) and done.dtype == torch.bool
    assert logp.shape == (7,) and torch.isfinite(nxt).all()
    if kind in ("mlp", "mopo"):
        assert torch.isinf(logp).all() and (logp > 0).all()  # no density: never truncated
    else:
        assert torch.isfinite(logp).all()
    again = world_from_checkpoint(load_checkpoint(worlds[kind], "world"))
    again.generator = torch.Generator().manual_seed(0)
    assert torch.allclose(again.step(s, a)[0], nxt)
    env = ModelEnv(world, blob["start_states"], threshold=-math.inf, max_steps=15)

    class Zero:
        def sample(self, obs, deterministic=False):
            return torch.zeros(obs.shape[0], 1)

        def to_env(self, raw):
            return raw

    b = rollout(env, Zero(), 5, seed=1)
    assert b.mask.any(0).all() and b.lengths.max() <= 15


@pytest.mark.parametrize("kind", KINDS)
def test_world_is_a_gymnasium_env(worlds, kind):
    env = gym.make("mood/World-v0", world=str(worlds[kind]))
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    _, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and "log_p" in info
    vec = gym.make_vec("mood/World-v0", num_envs=3, vectorization_mode="sync", world=str(worlds[kind]))
    o, _ = vec.reset(seed=0)
    o2, r, te, tr, _ = vec.step(vec.action_space.sample())
    assert o2.shape == (3, 4) and r.shape == (3,)


def test_mopo_penalises_the_reward(worlds):
    world = world_from_checkpoint(load_checkpoint(worlds["mopo"], "world"))
    s, a = torch.zeros(4, 4), torch.zeros(4, 1)
    world.generator = torch.Generator().manual_seed(0)
    _, r_pen, _ = world.predict(s, a)
    world.penalty = 0.0
    world.generator = torch.Generator().manual_seed(0)
    _, r_raw, _ = world.predict(s, a)
    assert (r_pen < r_raw).all()


def test_one_unusable_prediction_in_20000_is_reported_as_a_count():
    """fit-mapper's summary once printed 'usable predictions 100.0%' when 1 row of 20,000 exploded."""
    e = {"s_next_mae": 0.09, "copy_s_next_mae": 0.24, "reward_mae": 0.1, "copy_reward_mae": 0.5, "rows": 20000}
    bad, good = format_errors({"test": {**e, "finite_fraction": 19999 / 20000},
                               "train": {**e, "finite_fraction": 1.0}})
    assert "unusable predictions 1 of 20000 rows" in bad and "100.0%" not in bad
    assert "unusable" not in good


def test_gae_bootstraps_on_truncation_but_not_on_termination():
    rewards = torch.ones(2, 2)
    values = torch.zeros(2, 2)
    next_values = torch.full((2, 2), 10.0)
    mask = torch.ones(2, 2, dtype=torch.bool)
    terminated = torch.tensor([[False, False], [True, False]])  # episode 0 terminates, 1 is truncated
    adv = gae(rewards, values, next_values, terminated, mask, gamma=0.5, lam=1.0)
    assert adv[1, 0] == 1.0  # r, no bootstrap after termination
    assert adv[1, 1] == 1.0 + 0.5 * 10  # r + gamma V(s_T) after truncation
    assert adv[0, 0] == (1 + 0.5 * 10) + 0.5 * adv[1, 0]


def _ppo_after_one_update(batch, **cfg):
    from mood_cli.agents.policy import GaussianPolicy
    from mood_cli.agents.ppo import PPO, PPOConfig

    torch.manual_seed(0)
    agent = PPO(GaussianPolicy(3, 1, [-1.0], [1.0]), PPOConfig(**cfg))
    agent.update(batch)
    return torch.cat([p.detach().flatten() for p in agent.critic.parameters()])


def test_ppo_ood_terminal_treats_an_ood_truncation_as_a_termination():
    from mood_cli.envs.rollouts import EpisodeBatch

    g = torch.Generator().manual_seed(0)
    T, N = 6, 4
    ood = torch.zeros(T, N, dtype=torch.bool)
    ood[5, 0] = ood[3, 1] = True  # two episodes cut by log p < c
    mask = torch.ones(T, N, dtype=torch.bool)
    mask[4:, 1] = False
    terminated = torch.zeros(T, N, dtype=torch.bool)
    terminated[5, 2] = True

    def batch(term):
        return EpisodeBatch(torch.randn(T, N, 3, generator=g), torch.randn(T, N, 1, generator=g),
                            torch.zeros(T, N, 1), torch.ones(T, N), torch.randn(T, N, 3, generator=g), term,
                            ood, ood, mask)

    b = batch(terminated)
    as_terminal = _ppo_after_one_update(b, ood_bootstrap=False)
    relabelled = EpisodeBatch(**{**vars(b), "terminated": terminated | ood})
    assert torch.equal(as_terminal, _ppo_after_one_update(relabelled))  # the same update as a termination there
    assert not torch.equal(as_terminal, _ppo_after_one_update(b))  # and not the bootstrapping default's


def test_soft_chi2_conjugate_is_smooth_at_zero():
    y = torch.tensor([-1e-4, 0.0, 1e-4])
    f = soft_chi2_conjugate(y)
    assert abs(f[1]) < 1e-8 and torch.allclose(f, y, atol=1e-6)  # f*(y) ~ y near 0


STATS = {"reinforce": ["loss", "return_mean", "return_std"],
         "ppo": ["policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "explained_variance"],
         "optidice": ["nu_loss", "e_loss", "policy_loss", "w_mean", "w_std", "w_max", "lambda"]}
MODEL = ["model_return", "model_length", "truncation_rate", "termination_rate"]
DIMS = {"InvertedPendulum-v5": (4, 1), "Hopper-v5": (11, 3)}


def metric_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _train(tmp_path, name, **kw):
    """Train 4 episodes (2 per batch, an evaluation after each); check what every such run must show."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    out = tmp_path / f"{name}.pt"
    res = run_train_policy(TrainPolicyConfig(str(out), episodes=4, batch_episodes=2, eval_every=2, eval_episodes=2,
                                             max_steps=25 if "world" in kw else None, quiet=True, device="cpu", **kw))
    assert out.is_file() and math.isfinite(res.final_real_return)
    rows = metric_rows(tmp_path / name / "metrics.csv")
    algo = kw.get("algo", "reinforce")
    model = MODEL if algo != "optidice" else []
    world = load_checkpoint(kw["world"], "world") if "world" in kw else {}
    cuts = ["cut_unusable"] if world else []  # every world's run counts its unusable predictions' cuts
    cuts += [f"cut_{f}" for f in ("state", "action", "transition")] if world.get("factor_thresholds") else []
    assert list(rows[0]) == ["wall_s", "episodes", "real_return", "real_return_se", *model, *cuts, *STATS[algo]]
    assert [int(r["episodes"]) for r in rows] == [0, 2, 4]
    assert all(v == "nan" for k, v in rows[0].items() if k in model + STATS[algo])  # before any update
    for r in rows[1:]:
        assert all(math.isfinite(float(r[k])) for k in STATS[algo] if k != "explained_variance")
        assert all(float(r[k]) >= 0 for k in cuts)
        if model:
            assert 0 < float(r["model_length"]) <= (25 if "world" in kw else 1000)
            assert 0 <= float(r["truncation_rate"]) <= 1 and 0 <= float(r["termination_rate"]) <= 1
    blob = load_checkpoint(out, "policy")
    env_id = blob["env_id"]
    assert (blob["policy_config"]["obs_dim"], blob["policy_config"]["act_dim"]) == DIMS[env_id]
    assert blob["final_eval"]["mean"] == res.final_real_return == pytest.approx(float(rows[-1]["real_return"]), 1e-5)
    assert not torch.allclose(blob["policy_state"]["log_std"], torch.tensor(-0.5))  # the updates reached the policy
    return res


@pytest.mark.parametrize("algo", ["reinforce", "ppo"])
def test_every_algorithm_in_every_world_on_inverted_pendulum(worlds, tmp_path, algo):
    labels = {"causal": "MOOD-CRL", "dense": "MOOD-RL", "mlp": "MLP", "mopo": "MOPO"}
    for kind in KINDS:
        assert _train(tmp_path, f"{kind}_{algo}", world=str(worlds[kind]), algo=algo).method == labels[kind]
    assert _train(tmp_path, f"online_{algo}", env="InvertedPendulum-v5", algo=algo).method == "Online"
    # the same seed gives the same run: identical metrics (but the clock) and identical weights
    _train(tmp_path, f"causal_{algo}_again", world=str(worlds["causal"]), algo=algo)
    strip = [{k: v for k, v in r.items() if k != "wall_s"} for r in metric_rows(tmp_path / f"causal_{algo}" /
                                                                                  "metrics.csv")]
    assert strip == [{k: v for k, v in r.items() if k != "wall_s"}
                     for r in metric_rows(tmp_path / f"causal_{algo}_again" / "metrics.csv")]
    a, b = (load_checkpoint(tmp_path / f"causal_{algo}{s}.pt", "policy")["policy_state"] for s in ("", "_again"))
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_grid_report_places_runs_in_the_papers_cells(worlds, ip_data, tmp_path):
    from mood_cli.stages.report import run_grid_report

    root = tmp_path / "exp"
    _train(root / "a", "crl", world=str(worlds["causal"]), algo="ppo", setting="ppo-low")
    _train(root / "b", "online", env="InvertedPendulum-v5", algo="ppo", setting="online-ppo")
    _train(root / "c", "optidice", data=str(ip_data), algo="optidice", setting="optidice-low")
    res = run_grid_report(str(root), str(tmp_path / "report"))
    cells = {(r["setting"], r["method"]) for r in res.rows}
    # Online serves both PPO columns; OptiDICE both low-data columns; MOOD-CRL only its own
    assert cells == {("ppo-low", "MOOD-CRL"), ("ppo-low", "Online"), ("ppo-medium", "Online"),
                     ("reinforce-low", "OptiDICE"), ("ppo-low", "OptiDICE")}
    assert "[paper 760]" in res.table_markdown and res.plot_path.read_bytes()[:4] == b"\x89PNG"
    budget = {r["method"]: r["episodes"] for r in res.rows}  # the table states each algorithm's budget
    assert f"at the final point: optidice {budget['OptiDICE']}, ppo {budget['MOOD-CRL']}" in res.table_markdown
    # runs.csv: one row per counted run (Online once, though it fills two cells), its final return and time
    with open(res.runs_path, newline="") as f:
        per_run = list(csv.DictReader(f))
    assert [(r["setting"], r["method"], r["folder"]) for r in per_run] == [
        ("online-ppo", "Online", "b/online"), ("optidice-low", "OptiDICE", "c/optidice"),
        ("ppo-low", "MOOD-CRL", "a/crl")]
    online = next(r for r in res.rows if r["method"] == "Online")
    assert float(per_run[0]["return"]) == online["return"] and float(per_run[0]["wall_s"]) > 0
    (root / "b" / "online" / "result.json").write_text("{not json")
    with pytest.raises(MoodError, match="online/result.json is not valid JSON"):
        run_grid_report(str(root), str(tmp_path / "report"))
    (root / "b" / "online" / "result.json").write_text("{}")
    # a run without result.json (still running, or killed) is listed, not counted: its last point is not final
    (root / "c" / "optidice" / "result.json").unlink()
    res = run_grid_report(str(root), str(tmp_path / "report"))
    assert ("reinforce-low", "OptiDICE") not in {(r["setting"], r["method"]) for r in res.rows}
    assert "unfinished (1): c/optidice" in res.table_markdown
    # the plain report, given runs by name, still shows it but says its point is not final
    from mood_cli.stages.report import ReportConfig, run_report

    folders = [str(root / "a" / "crl"), str(root / "c" / "optidice")]
    plain = run_report(ReportConfig(runs=folders, output=str(tmp_path / "plain")))
    assert f"not a final return (1): {root / 'c' / 'optidice'}" in plain.table_markdown
    assert "Unfinished" not in run_report(ReportConfig(runs=folders[:1], output=str(tmp_path / "p1"))).table_markdown


def test_optidice_learns_from_data_alone(ip_data, tmp_path):
    """300 gradient steps on the data alone raise the real return; the same seed gives the same run."""
    runs = []
    for name in ("a", "b"):
        out = tmp_path / f"{name}.pt"
        run_train_policy(TrainPolicyConfig(str(out), data=str(ip_data), algo="optidice", episodes=30, eval_every=10,
                                           eval_episodes=2, quiet=True, device="cpu"))
        runs.append((load_checkpoint(out, "policy"), metric_rows(tmp_path / name / "metrics.csv")))
    (blob, rows), (blob_b, rows_b) = runs
    assert blob["method"] == "OptiDICE" and list(rows[0])[4:] == STATS["optidice"]
    assert [int(r["episodes"]) for r in rows] == [0, 10, 20, 30]
    real = [float(r["real_return"]) for r in rows]
    assert real[-1] > 1.5 * real[0], real  # the untrained policy's return, then the learned one's (measured 25 -> 82)
    losses = [float(r["policy_loss"]) for r in rows[1:]]
    assert losses[-1] < losses[0]
    assert all(float(r["w_mean"]) > 0 and float(r["w_max"]) >= float(r["w_mean"]) for r in rows[1:])  # w >= 0
    assert all(torch.equal(blob["policy_state"][k], blob_b["policy_state"][k]) for k in blob["policy_state"])
    assert [{k: v for k, v in r.items() if k != "wall_s"} for r in rows] == \
        [{k: v for k, v in r.items() if k != "wall_s"} for r in rows_b]


def test_every_world_and_algorithm_on_hopper(tmp_path):
    data = tmp_path / "hopper.h5"
    run_collect(CollectConfig(env="Hopper-v5", episodes=12, output=str(data), seed=0, quiet=True))
    for kind in KINDS:
        world = fit_world(data, tmp_path, kind)
        for algo in ("reinforce", "ppo"):
            _train(tmp_path, f"h_{kind}_{algo}", world=str(world), algo=algo)
    _train(tmp_path, "h_online", env="Hopper-v5", algo="ppo")
    _train(tmp_path, "h_optidice", data=str(data), algo="optidice")
    # every world applies Hopper's termination rule: its rate is a measured fraction in every row
    rates = [float(r["termination_rate"]) for k in KINDS
             for r in metric_rows(tmp_path / f"h_{k}_ppo" / "metrics.csv")[1:]]
    assert np.isfinite(rates).all() and all(0 <= x <= 1 for x in rates)
