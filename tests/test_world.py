import math

import torch

from mood_cli.core.artifacts import load_checkpoint
from mood_cli.envs.rollouts import rollout
from mood_cli.envs.specs import TerminationRule
from mood_cli.models.termination import TerminationClassifier
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.models.worlds.flow import FlowWorld, perturbed
from mood_cli.models.worlds.model_env import ModelEnv


def test_perturbed_tuple_is_s_a_s_zero():
    s, a = torch.randn(5, 4), torch.randn(5, 1)
    x = perturbed(s, a)
    assert torch.equal(x[:, :4], s) and torch.equal(x[:, 4:5], a) and torch.equal(x[:, 5:9], s)
    assert (x[:, 9] == 0).all()


def test_world_rebuilds_from_checkpoint_and_conditions_on_true_state(ip_world):
    blob = load_checkpoint(ip_world, "world")
    world = world_from_checkpoint(blob)
    assert isinstance(world, FlowWorld) and blob["facts"]["env_id"] == "InvertedPendulum-v5"
    assert blob["mapper_config"]["outputs"] == list(range(5, 10))  # only s' and r are predicted
    s = blob["start_states"][:8]
    a = torch.zeros(8, 1)
    with torch.no_grad():
        u = world.mapper(world.flow.encode(perturbed(s, a)))
        x_hat = world.flow.decode(u)
    assert torch.allclose(x_hat[:, :4], s, atol=1e-3), "inverse must reproduce the true s"
    nxt, r, done, logp = world.step(s, a)
    assert nxt.shape == (8, 4) and r.shape == (8,) and done.dtype == torch.bool and logp.shape == (8,)


def test_termination_rule_of_inverted_pendulum():
    rule = [{"dims": [1], "low": -0.2, "high": 0.2}]
    s = torch.tensor([[0.0, 0.1, 0, 0], [0.0, 0.25, 0, 0], [0.0, -0.3, 0, 0], [math.nan, 0, 0, 0]])
    assert TerminationRule(rule)(s).tolist() == [False, True, True, True]


class Wild(FlowWorld):
    """A world whose predictions blow up, to exercise the safety net."""

    scale = math.inf

    def predict_factors(self, s, a):
        nxt, r, logp, factors = super().predict_factors(s, a)
        return nxt * self.scale, r * self.scale, logp, factors


def test_truncation_by_log_likelihood_and_non_finite_predictions(ip_world):
    blob = load_checkpoint(ip_world, "world")
    world = world_from_checkpoint(blob)
    world.box = None  # the log-p cut and the safety net alone (tests/test_state_box.py has the box's cut)
    starts = blob["start_states"]

    class Still:
        def sample(self, obs, deterministic=False):
            return torch.zeros(obs.shape[0], 1)

        def to_env(self, raw):
            return raw

    # c = +inf: every first step is out of distribution -> terminated with no reward (eq. (8)) ...
    env = ModelEnv(world, starts, threshold=math.inf)
    b = rollout(env, Still(), 6, seed=0)
    assert b.lengths.tolist() == [1] * 6 and b.ood[0].all() and b.terminated[0].all() and not b.truncated.any()
    assert (b.rewards == 0).all()
    # ... or, with cut="bootstrap", truncated, never terminated
    env = ModelEnv(world, starts, threshold=math.inf, cut="bootstrap")
    b = rollout(env, Still(), 6, seed=0)
    assert b.lengths.tolist() == [1] * 6 and b.ood[0].all() and b.truncated[0].all() and not b.terminated.any()
    # c = -inf: no truncation by log p; episodes end by termination or the time limit only
    env = ModelEnv(world, starts, threshold=-math.inf, max_steps=20)
    b = rollout(env, Still(), 6, seed=0)
    assert not b.ood.any()
    # non-finite predictions end the episode with zero reward and a finite state
    wild = Wild(world.facts, world.flow, world.mapper)
    for scale in (math.inf, 1e16):  # non-finite, or finite but exploded (a dense flow's inverse far from data)
        wild.scale = scale
        b = rollout(ModelEnv(wild, starts, threshold=-math.inf), Still(), 4, seed=0)
        assert b.lengths.tolist() == [1] * 4 and b.ood.all() and (b.rewards == 0).all()
        assert (b.next_obs.abs() < 1e6).all()


def test_learned_termination_and_the_ood_cut_compose(ip_world):
    """A step the learned rule ends is a termination with its reward, in either cut mode, never a cut."""
    blob = load_checkpoint(ip_world, "world")
    world = world_from_checkpoint(blob)
    world.facts["termination"] = []  # only the learned rule below decides
    clf = TerminationClassifier(world.obs_dim)
    clf.threshold.fill_(-math.inf)  # every next state terminates
    world.termination_model = clf
    starts = blob["start_states"]
    policy = Zero()
    for cut in ("terminal", "bootstrap"):
        b = rollout(ModelEnv(world, starts, threshold=math.inf, cut=cut), policy, 6, seed=0)
        assert b.lengths.tolist() == [1] * 6 and b.terminated[0].all()
        assert not b.ood.any() and not b.truncated.any() and (b.rewards[0] != 0).any()
    world.termination_model = None  # without the rule the same steps are cuts
    b = rollout(ModelEnv(world, starts, threshold=math.inf), policy, 6, seed=0)
    assert b.ood[0].all() and (b.rewards == 0).all()


class Zero:
    def sample(self, obs, deterministic=False):
        return torch.zeros(obs.shape[0], 1)

    def to_env(self, raw):
        return raw


def test_fast_inverse_matches_the_full_inverse(ip_world):
    """Starting each layer's inverse at F(s, a, s, 0)'s trace needs only the (s', r) generations."""
    blob = load_checkpoint(ip_world, "world")
    world = world_from_checkpoint(blob)
    assert world.passes == 2 and world.flow.passes == 4  # next states, then reward; vs the whole DAG
    s, a = blob["start_states"][:32], torch.rand(32, 1) * 6 - 3
    with torch.no_grad():
        full = world.flow.decode(world.mapper(world.flow.encode(perturbed(s, a))))
        nxt, r, logp = world.predict(s, a)
        logp_full = world.flow.log_prob(full)
    assert torch.allclose(nxt, full[:, 5:9], atol=1e-5) and torch.allclose(r, full[:, 9], atol=1e-5)
    assert torch.allclose(logp, logp_full, atol=1e-3), "log p from the last pass must equal the flow's density"


def test_compiled_step_agrees_with_the_eager_step(ip_world):
    """``step="compiled"`` (torch.compile, rows padded to a power of two) gives the eager rollout within 1e-5."""
    blob = load_checkpoint(ip_world, "world")
    world = world_from_checkpoint(blob)
    starts, c = blob["start_states"], blob["logp_threshold"]
    eager = ModelEnv(world, starts, threshold=c, max_steps=30, factor_thresholds=blob["factor_thresholds"],
                     step="eager")
    fast = ModelEnv(world, starts, threshold=c, max_steps=30, factor_thresholds=blob["factor_thresholds"],
                    step="compiled")
    with torch.no_grad():
        for rows in (3, 1):  # padded to 4, and a graph of its own
            eager.reset(rows, 7), fast.reset(rows, 7)
            idx, a = torch.arange(rows), torch.linspace(-1, 1, rows)[:, None]
            for _ in range(5):
                e, f = eager.step(idx, a), fast.step(idx, a)
                assert torch.allclose(e.obs, f.obs, atol=1e-5) and torch.allclose(e.reward, f.reward, atol=1e-5)
                assert torch.allclose(e.log_p, f.log_p, atol=1e-4, rtol=1e-5)
                assert torch.equal(e.terminated, f.terminated) and torch.equal(e.ood, f.ood)
    assert fast.predict.failed is None, fast.predict.failed  # it compiled, it did not fall back
    assert eager.cut_counts == fast.cut_counts
