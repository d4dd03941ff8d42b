#!/usr/bin/env bash
# One policy run with the default world step (`--step auto`) against the same run with `--step eager`, started
# together on two cores of an otherwise idle machine, one thread each: wall and CPU seconds of each (start-up and
# the real-env evaluations included), their ratios, and both final scores (equal up to the step's float rounding).
#
#   bash bench/policy_step.sh WORLD.pt [OUT_DIR]      # default OUT_DIR: runs/bench-policy-step
#   ALGO=reinforce EPISODES=1000 bash bench/policy_step.sh runs/fast/Hopper/r0/models/world-crl-low.pt
#
# Default run: PPO, 1500 episodes, seed 0, the fast preset's policy options (terminal OOD cut on the tuple score,
# evaluated every 100 episodes on 20 seeded real-env episodes). Writes OUT_DIR/{auto,eager}/ (the run folders)
# and OUT_DIR/summary.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 1 ] || { echo "usage: bash bench/policy_step.sh WORLD.pt [OUT_DIR]" >&2; exit 2; }
world=$1
[ -f "$world" ] || { echo "error: world checkpoint $world not found: pass a fit-mapper output" >&2; exit 2; }
out=${2:-runs/bench-policy-step}
ALGO=${ALGO:-ppo}
EPISODES=${EPISODES:-1500}
PY=${PYTHON:-$([ -x .venv/bin/python ] && echo .venv/bin/python || echo python)}
export OMP_NUM_THREADS=1
mkdir -p "$out"
run() {  # step kind: one train-policy run under /usr/bin/time, its wall and CPU seconds in OUT/KIND.time
  /usr/bin/time -f "%e %U %S" -o "$out/$1.time" $PY -m mood_cli --threads 1 train-policy --world "$world" \
    --algo "$ALGO" --episodes "$EPISODES" --seed 0 --ood-cut terminal --ood-score tuple --eval-every 100 \
    --eval-episodes 20 --step "$1" -q -o "$out/$1.pt"
}
run auto & a=$!
run eager & e=$!
wait $a $e
$PY - "$out" <<'PY' | tee "$out/summary.txt"
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
t = {}
for kind in ("auto", "eager"):
    wall, user, sys_ = map(float, (out / f"{kind}.time").read_text().split())
    res = json.loads((out / kind / "result.json").read_text())
    t[kind] = (wall, user + sys_)
    print(f"{kind:5s}  wall {wall:7.1f} s  cpu {user + sys_:7.1f} s  final {res['final_return']:.1f}")
print(f"auto / eager: wall {t['auto'][0] / t['eager'][0]:.2f}x, cpu {t['auto'][1] / t['eager'][1]:.2f}x")
PY
