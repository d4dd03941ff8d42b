"""``mood collect`` steps per second against raw env stepping with random actions.

    python bench/collect.py [--envs InvertedPendulum-v5 Hopper-v5 ...] [--episodes 200]

``collect`` plays a learning REINFORCE agent (a batch of envs, a policy forward per step, an
update per batch) and records every transition; the baseline steps one gymnasium env with
random actions and does nothing else. Target (issue 6): collect at least 80% of the raw rate.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from common import machine
from world_step import real_steps_per_second

from mood_cli.stages.collect import CollectConfig, run_collect


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="+", default=["InvertedPendulum-v5", "Hopper-v5", "Walker2d-v5",
                                                    "HalfCheetah-v5"])
    ap.add_argument("--episodes", type=int, default=200)
    args = ap.parse_args()
    print(f"machine: {machine()}")
    work = Path(tempfile.mkdtemp(prefix="mood-bench-"))
    print(f"{'env':22s} {'raw random':>12s} {'collect':>12s} {'ratio':>7s}")
    for env_id in args.envs:
        raw = real_steps_per_second(env_id)
        res = run_collect(CollectConfig(env=env_id, episodes=args.episodes, output=str(work / f"{env_id}.h5"),
                                        quiet=True))
        print(f"{env_id:22s} {raw:12,.0f} {res.steps_per_second:12,.0f} {res.steps_per_second / raw:6.0%}")


if __name__ == "__main__":
    main()
