"""Where a real-env rollout's time goes: gymnasium's own env steps, our env wrapper, the policy, the loop.

    python bench/rollout_split.py HalfCheetah-v5 2      # env id, number of 16-episode batches

Wraps ``RealEnv.step``, each gym env's ``step`` and the policy's ``sample`` with timers (an untrained
policy) and prints the split, so the share of the rollout that is the env itself (the ceiling for
``collect`` against raw stepping) is measured, not guessed.
"""

from __future__ import annotations

import sys
import time

import torch

from mood_cli.agents.policy import GaussianPolicy
from mood_cli.envs.real import RealEnv
from mood_cli.envs.rollouts import rollout


def main() -> None:
    env_id, batches = sys.argv[1], int(sys.argv[2])
    torch.set_num_threads(1)
    env = RealEnv(env_id, 16)
    policy = GaussianPolicy(env.obs_dim, env.act_dim, env.action_low.tolist(), env.action_high.tolist())
    spent = {"wrapper": 0.0, "policy": 0.0, "gym": 0.0}

    def timed(fn, key):
        def call(*args, **kwargs):
            t = time.perf_counter()
            out = fn(*args, **kwargs)
            spent[key] += time.perf_counter() - t
            return out
        return call

    env.step = timed(env.step, "wrapper")
    policy.sample = timed(policy.sample, "policy")
    for e in env.envs:
        e.step = timed(e.step, "gym")
    t, n = time.perf_counter(), 0
    for k in range(batches):
        n += int(rollout(env, policy, 16, seed=k).mask.sum())
    total = time.perf_counter() - t
    wrapper = spent["wrapper"] - spent["gym"]
    rest = total - spent["wrapper"] - spent["policy"]
    print(f"{env_id}: {n:,} transitions in {total:.2f} s, {total / n * 16 * 1e6:.0f} us per 16-env batch-step")
    for name, sec in (("gym env steps", spent["gym"]), ("RealEnv wrapper", wrapper), ("policy", spent["policy"]),
                      ("rollout loop", rest)):
        print(f"  {name:16s} {sec:6.2f} s  {sec / total:5.0%}")


if __name__ == "__main__":
    main()
