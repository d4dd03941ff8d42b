"""``mood collect`` steps per second against raw env stepping with random actions.

    python bench/collect.py [--envs InvertedPendulum-v5 Hopper-v5 ...] [--episodes N]

``collect`` plays a learning REINFORCE agent (a batch of envs, a policy forward per step, an
update per batch) and records every transition; the baseline steps one gymnasium env with
random actions and does nothing else. This VM's speed drifts by up to a third between
seconds, so the raw rate is measured just before and just after each collect run and the
ratio is taken against their mean. Target: collect at least 80% of the raw rate.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from common import machine
from world_step import around_real_env

from mood_cli.stages.collect import CollectConfig, run_collect

EPISODES = {"HalfCheetah-v5": 48}  # 48,000 transitions; 1000 episodes would be a million


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="+", default=["InvertedPendulum-v5", "Hopper-v5", "Walker2d-v5",
                                                    "HalfCheetah-v5"])
    ap.add_argument("--episodes", type=int, default=None,
                    help="episodes per env (default: 1000, HalfCheetah 48 since its episodes never end early)")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    work = Path(tempfile.mkdtemp(prefix="mood-bench-"))
    print(f"{'env':22s} {'raw before':>11s} {'collect':>9s} {'raw after':>10s} {'ratio':>6s} {'transitions':>12s}")
    for env_id in args.envs:
        cfg = CollectConfig(env=env_id, episodes=args.episodes or EPISODES.get(env_id, 1000),
                            output=str(work / f"{env_id}.h5"), quiet=True)
        real, before, after, res = around_real_env(env_id, lambda cfg=cfg: run_collect(cfg))
        ratio = res.steps_per_second / real
        print(f"{env_id:22s} {before:11,.0f} {res.steps_per_second:9,.0f} {after:10,.0f} {ratio:6.0%} "
              f"{res.transitions:12,d}")


if __name__ == "__main__":
    main()
