#!/usr/bin/env bash
# Learning check of the offline model-free baselines: IQL, TD3+BC and CQL trained from the InvertedPendulum-v5
# low split alone (the collector's episodes [0, 2000)), each at the published defaults, seeds 0, 1 and 2,
# 25,000 gradient steps, evaluated every 2,500 steps on 10 seeded real-env episodes (the final score is the
# mean of the last 3 evaluations). One run at a time, one thread. A data set already in $BENCH_DIR is reused.
#
#   bash bench/offline_learning.sh                 # iql td3bc cql
#   ALGOS="iql" SEEDS=0,1,2 STEPS=25000 bash bench/offline_learning.sh
#   ALGOS=cql SEEDS=0 STEPS=5000 EVAL_EVERY=100 bash bench/offline_learning.sh   # CQL at the fast preset's budget
#
# The runs stay in $BENCH_DIR (runs/bench-offline); the last lines print each run's final score.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${BENCH_DIR:-runs/bench-offline}
ALGOS=${ALGOS:-iql td3bc cql}
SEEDS=${SEEDS:-0,1,2}
STEPS=${STEPS:-25000}
EVAL_EVERY=${EVAL_EVERY:-250}  # episodes of 10 gradient steps
export OMP_NUM_THREADS=1
MOOD=".venv/bin/mood --threads 1"
mkdir -p "$OUT"
[ -f "$OUT/ip.h5" ] || $MOOD collect --env InvertedPendulum-v5 --episodes 3000 --seed 0 -o "$OUT/ip.h5" -q
[ -f "$OUT/low.h5" ] || $MOOD split "$OUT/ip.h5" --quality low -o "$OUT/low.h5"
for algo in $ALGOS; do
  start=$(date +%s)
  $MOOD train-policy --algo "$algo" --data "$OUT/low.h5" --steps "$STEPS" --eval-every "$EVAL_EVERY" --eval-episodes 10 \
    --seeds "$SEEDS" --device cpu -q -o "$OUT/$algo.pt"
  echo "$algo: $(( $(date +%s) - start )) s for seeds $SEEDS"
done
.venv/bin/python - "$OUT" $ALGOS <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
for algo in sys.argv[2:]:
    for res in sorted((out / algo).glob("seed*/result.json")):
        r = json.loads(res.read_text())
        print(f"{algo} {res.parent.name}: final {r['final_return']:.1f} (last {r['last_return']:.1f}), "
              f"{r['wall_s']:.0f} s")
PY
