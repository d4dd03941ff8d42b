"""The numba step of flow worlds (``--step fused``, what ``--step auto`` runs) against the torch step it replaces
at small batches."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from mood_cli.core.artifacts import load_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.models.fused import FUSED_MAX_ROWS, FusedFlowStep, fused_available
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.models.worlds.model_env import ModelEnv

needs_numba = pytest.mark.skipif(not fused_available(), reason="the fused step needs numba")


@pytest.fixture(scope="module")
def rl_next_world(tmp_path_factory, ip_data) -> Path:
    """A MOOD-RL world (the complete DAG: one inverse pass per (s', r) variable) whose flow models s' itself,
    with SiLU layers: every branch of the kernels the causal default does not take."""
    from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow
    from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper

    d = tmp_path_factory.mktemp("rl-next")
    run_fit_flow(FitFlowConfig(str(ip_data), str(d / "flow.pt"), None, no_graph=True, target="next", epochs=1,
                               hidden=(16, 16), activation="silu", quiet=True))
    run_fit_mapper(FitMapperConfig(str(ip_data), output=str(d / "world.pt"), flow=str(d / "flow.pt"), epochs=1,
                                   hidden=(32, 32), quiet=True))
    return d / "world.pt"


@needs_numba
@pytest.mark.parametrize("which", ["ip_world", "rl_next_world"])
def test_fused_prediction_agrees_with_the_torch_prediction(which, request):
    """s', r, log p and its three factors within float32 rounding of the torch path, at every small batch."""
    blob = load_checkpoint(request.getfixturevalue(which), "world")
    world = world_from_checkpoint(blob).eval()
    fused = FusedFlowStep(world)
    starts = blob["start_states"]
    gen = torch.Generator().manual_seed(0)
    for rows in (1, 7, FUSED_MAX_ROWS):
        s = starts[torch.randint(len(starts), (rows,), generator=gen)]
        a = torch.rand(rows, world.act_dim, generator=gen) * 6 - 3
        with torch.no_grad():
            want = world.predict_factors(s, a)
        got = fused(s, a)
        for w, g in zip(want, got, strict=True):
            assert g.dtype == torch.float32 and g.shape == w.shape
            assert torch.allclose(g, w, atol=1e-5, rtol=1e-5), (rows, float((g - w).abs().max()))
        again = fused(s, a)
        assert all(torch.equal(x, y) for x, y in zip(got, again, strict=True))


@needs_numba
def test_the_check_kernel_flags_what_usable_and_the_termination_rule_flag():
    """ok and done from the kernel equal usable() and TerminationRule on finite, bounded, exploded, NaN and
    infinite predictions, at and beside each bound."""
    from mood_cli.envs.specs import TerminationRule
    from mood_cli.models import fused_kernels
    from mood_cli.models.worlds.base import EXPLODED, StateBox, usable

    rule = TerminationRule([{"dims": [0], "low": 0.8, "high": 2.0}, {"dims": [1, 2], "low": -1.0, "high": 1.0}])
    nxt = torch.tensor([[1.0, 0.0, 0.0], [0.8, -1.0, 1.0], [0.79, 0.0, 0.0], [1.0, 0.0, 1.01], [2.0, 2e6, 0.0],
                        [1.0, math.nan, 0.0], [1.0, 0.0, -math.inf], [1.5, 0.5, 0.5], [1.0, 0.0, 0.0]])
    r = torch.tensor([0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, 3e6])
    empty = np.zeros(0, np.float32)
    ok, done = fused_kernels.check(nxt.numpy(), r.numpy(), rule.dims.numpy(), rule.low.numpy(),
                                   rule.high.numpy(), np.float32(EXPLODED), empty, empty)
    assert ok.tolist() == usable(nxt, r).tolist() == [True, True, True, True, False, False, False, False, False]
    assert done.tolist() == rule(nxt).tolist() == [False, False, True, True, True, True, True, False, False]
    # a support box: a row with a dimension outside it is not ok (bounds inclusive), as StateBox.inside says
    box = StateBox(torch.tensor([0.8, -1.0, -1.0]), torch.tensor([1.5, 1.0, 1.0]), 0.0)
    ok, _ = fused_kernels.check(nxt.numpy(), r.numpy(), rule.dims.numpy(), rule.low.numpy(), rule.high.numpy(),
                                np.float32(EXPLODED), box.low.numpy(), box.high.numpy())
    assert ok.tolist() == (usable(nxt, r) & box.inside(nxt)).tolist() == [True, True, False, False, False, False,
                                                                          False, False, False]


@needs_numba
def test_fused_rollout_cuts_and_terminates_like_the_torch_rollout(ip_world):
    """A ModelEnv with ``step="fused"`` steps the same episodes: equal flags and cut counts, states within 1e-5;
    above FUSED_MAX_ROWS it steps through torch, bit for bit."""
    blob = load_checkpoint(ip_world, "world")
    world = world_from_checkpoint(blob)
    starts = blob["start_states"]
    probe = ModelEnv(world, starts, step="eager")
    probe.reset(FUSED_MAX_ROWS, 3)
    first = probe.step(torch.arange(FUSED_MAX_ROWS), torch.linspace(-3, 3, FUSED_MAX_ROWS)[:, None])
    c = float(first.log_p.median())  # a threshold that cuts some episodes early
    kw = {"threshold": c, "max_steps": 30, "factor_thresholds": blob["factor_thresholds"]}
    plain, fast = ModelEnv(world, starts, step="eager", **kw), ModelEnv(world, starts, step="fused", **kw)
    with torch.no_grad():
        for rows in (5, FUSED_MAX_ROWS + 8):
            plain.reset(rows, 3), fast.reset(rows, 3)
            a = torch.linspace(-3, 3, rows)[:, None]
            idx = torch.arange(rows)
            exact = True  # every step so far through torch
            for _ in range(5):
                exact = exact and len(idx) > FUSED_MAX_ROWS
                p, f = plain.step(idx, a), fast.step(idx, a)
                assert torch.equal(p.terminated, f.terminated) and torch.equal(p.ood, f.ood)
                if exact:
                    assert torch.equal(p.obs, f.obs) and torch.equal(p.log_p, f.log_p)
                assert torch.allclose(p.obs, f.obs, atol=1e-5) and torch.allclose(p.reward, f.reward, atol=1e-5)
                assert torch.allclose(p.log_p, f.log_p, atol=1e-4, rtol=1e-5)
                alive = ~(p.terminated | p.truncated)
                idx, a = idx[alive], a[alive]
                if not len(idx):
                    break
    assert plain.cut_counts == fast.cut_counts and plain.cut_counts["cuts"] > 0


@needs_numba
def test_fused_refuses_worlds_it_has_no_kernel_for(ip_data, tmp_path):
    from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper

    run_fit_mapper(FitMapperConfig(str(ip_data), output=str(tmp_path / "mlp.pt"), kind="mlp", epochs=1,
                                   hidden=(16,), quiet=True))
    blob = load_checkpoint(tmp_path / "mlp.pt", "world")
    with pytest.raises(MoodError, match="--step fused cannot run: the fused kernels step a flow world"):
        ModelEnv(world_from_checkpoint(blob), blob["start_states"], step="fused")
    auto = ModelEnv(world_from_checkpoint(blob), blob["start_states"])  # auto: eager, saying why
    assert auto.step_choice.kind == "eager" and "flow world" in auto.step_choice.reason


@needs_numba
def test_train_policy_steps_fused_by_default_and_records_it(ip_world, tmp_path):
    """`train-policy` in a flow world runs the fused step by default, says so in config.yaml and log.txt and
    records it in the checkpoint; the same seed, threads and step kind give the same bits."""
    import yaml

    from mood_cli.stages.configs import TrainPolicyConfig
    from mood_cli.stages.train_policy import run_train_policy

    outs = [tmp_path / "a.pt", tmp_path / "b.pt"]
    for out in outs:
        res = run_train_policy(TrainPolicyConfig(world=str(ip_world), algo="ppo", episodes=20, eval_every=10,
                                                 eval_episodes=2, output=str(out), quiet=True))
        assert out.exists() and res.final_real_return > 0 and res.world_step.startswith("fused (auto: numba")
    blobs = [load_checkpoint(out, "policy") for out in outs]
    assert blobs[0]["world_step"] == "fused" and blobs[0]["provenance"]["config"]["step_used"] == "fused"
    assert blobs[0]["provenance"]["config"]["step"] == "auto"
    config = yaml.safe_load((tmp_path / "a" / "config.yaml").read_text())
    assert config["step"] == "auto" and config["step_used"] == "fused"
    assert "world step: fused (auto: numba kernels" in (tmp_path / "a" / "log.txt").read_text()
    weights = [{k: v for k, v in b.items() if isinstance(v, torch.Tensor)} for b in blobs]
    assert weights[0].keys() == weights[1].keys() and all(torch.equal(weights[0][k], weights[1][k])
                                                          for k in weights[0])
    rows = [[{k: v for k, v in row.items() if k != "wall_s"}
             for row in csv.DictReader((tmp_path / n / "metrics.csv").open())] for n in ("a", "b")]
    assert rows[0] == rows[1] and len(rows[0]) == 3


@needs_numba
def test_a_rows_kernel_result_does_not_depend_on_its_batch(ip_world):
    """The kernels' encode and inverse of a row alone are, bit for bit, that row's inside a batch of 9."""
    blob = load_checkpoint(ip_world, "world")
    fused = FusedFlowStep(world_from_checkpoint(blob))
    k, p, lay = fused.kernels, fused.params, fused.layout
    s = blob["start_states"][:9].numpy().copy()
    a = (torch.linspace(-3, 3, 9)[:, None]).numpy().copy()
    args = (p, lay, fused.code, fused.mean, fused.std)
    batch = k.encode(s, a, *args, fused.delta, fused.log_slope)
    for r in (0, 4, 8):
        alone = k.encode(s[r:r + 1], a[r:r + 1], *args, fused.delta, fused.log_slope)
        assert (alone[0][0] == batch[0][r]).all() and (alone[1][:, 0] == batch[1][:, r]).all()
    u, shifts, log_scales = batch
    dec = k.decode(u, shifts, log_scales, *args, fused.obs_dim, fused.act_dim, fused.passes, fused.delta,
                   fused.log_slope)
    one = k.decode(u[4:5].copy(), shifts[:, 4:5].copy(), log_scales[:, 4:5].copy(), *args, fused.obs_dim,
                   fused.act_dim, fused.passes, fused.delta, fused.log_slope)
    assert all((x[0] == y[4]).all() for x, y in zip(one, dec, strict=True))


@needs_numba
def test_the_gymnasium_world_env_steps_fused(ip_world):
    """``mood/World-v0`` steps fused by default: a standard env, the eager env's episode within float rounding;
    ``fused=True`` is still accepted (deprecated)."""
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import mood_cli  # noqa: F401  (registers mood/World-v0)

    plain = gym.make("mood/World-v0", world=str(ip_world), step="eager")
    fast = gym.make("mood/World-v0", world=str(ip_world))
    assert fast.unwrapped.model_env.step_choice.kind == "fused"
    assert gym.make("mood/World-v0", world=str(ip_world), fused=True).unwrapped.model_env.step_choice.kind == "fused"
    check_env(fast.unwrapped, skip_render_check=True)
    (o1, _), (o2, _) = plain.reset(seed=4), fast.reset(seed=4)
    assert (o1 == o2).all()
    for t in range(5):
        a = np.array([0.3 * (-1) ** t], dtype=np.float32)
        s1, r1, te1, tr1, _ = plain.step(a)
        s2, r2, te2, tr2, _ = fast.step(a)
        assert np.allclose(s1, s2, atol=1e-5) and abs(r1 - r2) < 1e-5 and (te1, tr1) == (te2, tr2)
        if te1 or tr1:
            break


def test_fused_without_numba_is_one_clear_error_and_auto_falls_back(ip_world, monkeypatch):
    from mood_cli.models import steps
    from mood_cli.stages import train_policy
    from mood_cli.stages.configs import TrainPolicyConfig

    monkeypatch.setattr(train_policy, "fused_available", lambda: False)
    monkeypatch.setattr(steps, "fused_available", lambda: False)
    for cfg in (TrainPolicyConfig(world=str(ip_world), step="fused", output="x.pt"),
                TrainPolicyConfig(world=str(ip_world), fused=True, output="x.pt")):  # the deprecated spelling
        with pytest.raises(MoodError, match=r"fused step needs numba.*pip install numba"):
            train_policy.check_train_policy(cfg)
    blob = load_checkpoint(ip_world, "world")
    choice = steps.choose_step(world_from_checkpoint(blob), "auto")
    assert choice.kind == "eager" and choice.reason == "auto: numba is not installed (pip install numba)"


def test_step_options_that_contradict_or_do_not_apply_are_refused(ip_world):
    from mood_cli.stages.configs import TrainPolicyConfig
    from mood_cli.stages.train_policy import check_train_policy

    for cfg, match in ((TrainPolicyConfig(world=str(ip_world), step="eager", fused=True), "contradict --step"),
                       (TrainPolicyConfig(world=str(ip_world), step="turbo"), "unknown --step 'turbo'"),
                       (TrainPolicyConfig(env="InvertedPendulum-v5", step="fused"), "--step apply to training")):
        with pytest.raises(MoodError, match=match):
            check_train_policy(cfg)


@needs_numba
@pytest.mark.parametrize("inputs", [3, 8, 26, 41])
def test_the_kernels_product_adds_its_terms_in_input_order(inputs):
    """The kernels' product (eight inputs a sweep) is, bit for bit, one float32 term added at a time in
    input order, then the bias: the order a row's result must not depend on."""
    from mood_cli.models import fused_kernels

    rng = np.random.default_rng(inputs)
    x = rng.standard_normal((5, inputs)).astype(np.float32)
    wt = rng.standard_normal((inputs, 37)).astype(np.float32)
    b = rng.standard_normal(37).astype(np.float32)
    out = np.empty((5, 37), np.float32)
    fused_kernels._linear(x, wt, b, out)
    want = np.zeros((5, 37), np.float32)
    for i in range(inputs):
        want = want + x[:, i:i + 1] * wt[i]
    assert np.array_equal(out, want + b)
