"""The shared rollout loop and the policy's per-step path: what every algorithm's data rests on."""

from dataclasses import fields

import numpy as np
import torch

from mood_cli.agents.policy import GaussianPolicy, PolicyActor
from mood_cli.agents.training import TrainLoop, make_agent
from mood_cli.data.datasets import load_dataset
from mood_cli.envs.real import RealEnv
from mood_cli.envs.rollouts import EpisodeBatch, rollout, rollout_arrays
from mood_cli.stages.collect import CollectConfig, one_thread, run_collect


def _policy(env: RealEnv, seed: int = 0) -> GaussianPolicy:
    torch.manual_seed(seed)
    policy = GaussianPolicy(env.obs_dim, env.act_dim, env.action_low.tolist(), env.action_high.tolist())
    policy.norm.update(torch.randn(100, env.obs_dim) * 3 + 1)  # a non-trivial normaliser
    return policy


def test_policy_step_path_matches_the_module_and_distribution():
    env = RealEnv("Hopper-v5", 1)
    policy = _policy(env)
    obs = torch.randn(9, env.obs_dim)
    with torch.no_grad():
        mu = policy.mu(policy.norm(obs))
        assert torch.equal(policy.mean_action(obs), mu)
        assert torch.equal(policy.sample(obs, deterministic=True), mu)
        torch.manual_seed(5)
        fast = policy.sample(obs)
        torch.manual_seed(5)
        ref = torch.distributions.Normal(mu, policy.log_std.exp().expand_as(mu)).sample()
    assert torch.equal(fast, ref)
    env.close()


def test_rollout_records_each_episode_until_it_ends_and_matches_stepping_one_env():
    n = 5
    env = RealEnv("Hopper-v5", n)
    policy = _policy(env)
    torch.manual_seed(1)
    batch = rollout(env, policy, n, seed=100)
    lengths = batch.lengths
    assert lengths.min() >= 1 and int(batch.mask.sum()) == int(lengths.sum())
    for i in range(n):
        L = int(lengths[i])
        assert batch.mask[:L, i].all() and not batch.mask[L:, i].any()
        ended = batch.terminated[:L, i] | batch.truncated[:L, i]
        assert bool(ended[-1]) and not ended[:-1].any()  # the last recorded step, and only it, ends the episode
        assert torch.equal(batch.obs[1:L, i], batch.next_obs[: L - 1, i])  # s_{t+1} is the previous s'
    # Replaying episode 2's recorded actions in a fresh env gives the recorded states and rewards.
    one = RealEnv("Hopper-v5", 1)
    obs0 = one.reset(1, seed=100 + 2)
    assert torch.equal(obs0[0], batch.obs[0, 2])
    for t in range(int(lengths[2])):
        res = one.step(torch.tensor([0]), batch.actions[t, 2][None])
        np.testing.assert_array_equal(res.obs[0].numpy(), batch.next_obs[t, 2].numpy())
        assert float(res.reward[0]) == float(batch.rewards[t, 2])
    env.close()
    one.close()


def _same_batches(a: EpisodeBatch, b: EpisodeBatch) -> None:
    for f in fields(EpisodeBatch):
        x, y = getattr(a, f.name), getattr(b, f.name)
        assert x.dtype == y.dtype and x.shape == y.shape and torch.equal(x, y), f.name


def test_numpy_rollout_with_the_policy_actor_is_the_torch_rollout_bit_for_bit():
    # 8 Hopper episodes: 24 action draws per step at first (torch's vectorised normal), under 16 later (its scalar one)
    env, other = RealEnv("Hopper-v5", 8), RealEnv("Hopper-v5", 8)
    policy = _policy(env)
    with one_thread():
        for seed in (100, 200):
            torch.manual_seed(seed)
            ref = rollout(env, policy, 8, seed=seed)
            torch.manual_seed(seed)
            fast = rollout_arrays(other, PolicyActor(policy), 8, seed=seed)
            assert len(set(ref.lengths.tolist())) > 1  # episodes of different lengths: the alive set shrank
            _same_batches(ref, fast)
            after = torch.randn(())
            torch.manual_seed(seed)
            rollout(env, policy, 8, seed=seed)
            assert torch.randn(()) == after  # the global generator is left where rollout leaves it
    env.close()
    other.close()


def test_collect_writes_what_the_generic_train_loop_plays(tmp_path):
    """``collect``'s numpy loop against TrainLoop on ``rollout``: three learning updates, the same rows."""
    cfg = CollectConfig(env="Hopper-v5", episodes=40, output=str(tmp_path / "d.h5"), quiet=True)
    run_collect(cfg)
    data = load_dataset(cfg.output)
    rows: list[list[torch.Tensor]] = []
    with one_thread():
        torch.manual_seed(cfg.seed)
        env = RealEnv(cfg.env, cfg.batch_episodes)
        agent = make_agent("reinforce", env, {"lr": cfg.lr, "gamma": cfg.gamma, "batch_episodes": cfg.batch_episodes,
                                              "episodes_per_update": cfg.episodes_per_update})
        TrainLoop(env, agent, cfg.episodes, cfg.seed).run(lambda done, b, stats: rows.append(
            [b.episode_major(x) for x in (b.obs, b.actions, b.rewards, b.next_obs, b.terminated)]))
    env.close()
    for i, key in enumerate(("observations", "actions", "rewards", "next_observations", "terminals")):
        ref = torch.cat([r[i] for r in rows]).numpy()
        got = getattr(data, key)
        assert got.dtype == ref.dtype and np.array_equal(got.view(np.uint8), ref.view(np.uint8)), key


def test_evaluation_through_the_numpy_loop_plays_the_torch_rollout():
    """evaluate_policy's PolicyActor path gives rollout's episodes, deterministic and sampled, bit for bit."""
    from mood_cli.agents.evaluation import EVAL_SEED, evaluate_policy

    env, other = RealEnv("Walker2d-v5", 6), RealEnv("Walker2d-v5", 6)
    policy = _policy(env, seed=3)
    for deterministic in (True, False):
        torch.manual_seed(11)
        ref = rollout(env, policy, 6, EVAL_SEED + 2 * 1000, deterministic=deterministic)
        torch.manual_seed(11)
        got = evaluate_policy(other, policy, 6, seed=2, deterministic=deterministic)
        assert got.returns == ref.returns.tolist() and got.lengths == ref.lengths.tolist()
        assert len(set(got.lengths)) > 1
    env.close()
    other.close()
