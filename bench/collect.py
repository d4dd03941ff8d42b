"""``mood collect`` steps per second against raw env stepping with random actions, and where collect's time goes.

    python bench/collect.py [--envs InvertedPendulum-v5 Hopper-v5 ...] [--episodes N] [--no-split]

``collect`` plays a learning REINFORCE agent (a batch of envs, a policy forward per step, an
update per batch) and records every transition; the baseline steps one ``gymnasium.make`` env
with precomputed random actions and does nothing else. This VM's speed drifts by up to a third
between seconds, so the raw rate is measured just before and just after each collect run and the
ratio is taken against their mean. Target: collect at least 80% of the raw rate.

The second table is a second collect run with timers around the envs' own ``step`` and ``reset``
(``gym env``), the policy's per-step forward (``policy``), the REINFORCE update (``update``) and
everything else (``rest``: the numpy stepping wrapper, the rollout loop, the batch's tensors and
the recording), as shares of that run's time. The ``gym env`` share is about the ratio collect
could reach if everything else cost nothing (its envs step unwrapped, and raw stepping's reset
rate differs), so it shows what the env itself costs against what mood adds.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from common import machine
from world_step import around_real_env

from mood_cli.agents import training
from mood_cli.stages import collect
from mood_cli.stages.collect import CollectConfig, run_collect

EPISODES = {"HalfCheetah-v5": 48}  # 48,000 transitions; 1000 episodes would be a million


def _timed(fn: Callable[..., Any], spent: dict[str, float], key: str) -> Callable[..., Any]:
    def call(*args: Any, **kwargs: Any) -> Any:
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[key] = spent.get(key, 0.0) + time.perf_counter() - t
    return call


def split_run(cfg: CollectConfig) -> tuple[dict[str, float], collect.CollectResult]:
    """One collect run with timers; returns seconds per part (``total``: the collect loop's wall time)."""
    spent: dict[str, float] = {}
    real_env, actor, make_agent = collect.RealEnv, training.PolicyActor, collect.make_agent

    class TimedEnv(real_env):  # collect makes all its envs up front (one per episode of a batch)
        def __init__(self, *args: Any) -> None:
            super().__init__(*args)
            for env in self.envs:
                env.step, env.reset = _timed(env.step, spent, "gym env"), _timed(env.reset, spent, "gym env")

    class TimedActor(actor):
        __call__ = _timed(actor.__call__, spent, "policy")

    def timed_agent(*args: Any, **kwargs: Any) -> Any:
        agent = make_agent(*args, **kwargs)
        agent.update = _timed(agent.update, spent, "update")
        return agent

    collect.RealEnv, training.PolicyActor, collect.make_agent = TimedEnv, TimedActor, timed_agent
    try:
        res = run_collect(cfg)
    finally:
        collect.RealEnv, training.PolicyActor, collect.make_agent = real_env, actor, make_agent
    spent["total"] = res.transitions / res.steps_per_second
    return spent, res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="+", default=["InvertedPendulum-v5", "Hopper-v5", "Walker2d-v5",
                                                    "HalfCheetah-v5"])
    ap.add_argument("--episodes", type=int, default=None,
                    help="episodes per env (default: 1000, HalfCheetah 48 since its episodes never end early)")
    ap.add_argument("--no-split", action="store_true", help="skip the second, timed-in-parts collect run")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    work = Path(tempfile.mkdtemp(prefix="mood-bench-"))
    print(f"{'env':22s} {'raw before':>11s} {'collect':>9s} {'raw after':>10s} {'ratio':>6s} {'transitions':>12s}")
    cfgs = {}
    for env_id in args.envs:
        cfg = cfgs[env_id] = CollectConfig(env=env_id, episodes=args.episodes or EPISODES.get(env_id, 1000),
                                           output=str(work / f"{env_id}.h5"), quiet=True)
        real, before, after, res = around_real_env(env_id, lambda cfg=cfg: run_collect(cfg))
        print(f"{env_id:22s} {before:11,.0f} {res.steps_per_second:9,.0f} {after:10,.0f} "
              f"{res.steps_per_second / real:6.0%} {res.transitions:12,d}", flush=True)
    if args.no_split:
        return
    print(f"\n{'where collect spends':22s} {'gym env':>8s} {'policy':>7s} {'update':>7s} {'rest':>6s}")
    for env_id, cfg in cfgs.items():
        spent, _ = split_run(CollectConfig(**{**cfg.__dict__, "output": str(work / f"{env_id}-split.h5")}))
        parts = [spent.get(k, 0.0) for k in ("gym env", "policy", "update")]
        rest = spent["total"] - sum(parts)
        shares = " ".join(f"{p / spent['total']:{w}.0%}" for p, w in zip([*parts, rest], (8, 7, 7, 6), strict=True))
        print(f"{env_id:22s} {shares}", flush=True)


if __name__ == "__main__":
    main()
