"""``mood collect`` steps per second against raw env stepping with random actions.

    python bench/collect.py [--envs InvertedPendulum-v5 Hopper-v5 ...] [--episodes 200] [--workers 1 2]

``collect`` plays a learning REINFORCE agent (a batch of envs, a policy forward per step, an
update per batch) and records every transition; the baseline steps one gymnasium env with
random actions and does nothing else. ``--workers`` lists the ``mood collect --workers`` values
to time (env stepping in that many processes; worker start-up is not timed, as env creation is
not for one process). Target (issue 6): collect at least 80% of the raw rate.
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
    ap.add_argument("--workers", nargs="+", type=int, default=[1])
    args = ap.parse_args()
    print(f"machine: {machine()}")
    work = Path(tempfile.mkdtemp(prefix="mood-bench-"))
    print(f"{'env':22s} {'raw random':>12s} " + " ".join(f"{f'workers {w}':>18s}" for w in args.workers))
    for env_id in args.envs:
        raw = real_steps_per_second(env_id)
        cells = []
        for w in args.workers:
            res = run_collect(CollectConfig(env=env_id, episodes=args.episodes, output=str(work / f"{env_id}-{w}.h5"),
                                            quiet=True, workers=w))
            cells.append(f"{res.steps_per_second:9,.0f} ({res.steps_per_second / raw:4.0%})")
        print(f"{env_id:22s} {raw:12,.0f} " + " ".join(f"{c:>18s}" for c in cells), flush=True)


if __name__ == "__main__":
    main()
