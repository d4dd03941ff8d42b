#!/usr/bin/env bash
# The whole MOOD-CRL pipeline on InvertedPendulum-v5 at a small budget (about 10 minutes on
# 2 cores), from a fresh clone: set-up, collect, split, fit-flow, fit-mapper, train-policy,
# evaluate, and a results table (random policy / best 10% of data / MOOD-CRL) with a
# learning-curve PNG in runs/ip-example/report/.
#
# Budgets can be raised through the environment, e.g. the paper's:
#   FLOW_EPOCHS=2000 MAPPER_EPOCHS=1000 POLICY_EPISODES=5000 bash examples/inverted_pendulum.sh
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
MOOD=".venv/bin/mood"
R="${RUN_DIR:-runs/ip-example}"
SEED="${SEED:-0}"
GRAPH=graphs/inverted_pendulum.yaml

$MOOD collect --env InvertedPendulum-v5 --episodes 3000 --seed "$SEED" -o "$R/data.h5" -q
$MOOD split "$R/data.h5" --quality low -o "$R/low.h5"
$MOOD split "$R/data.h5" --quality medium --seed "$SEED" -o "$R/medium.h5"
$MOOD fit-flow "$R/low.h5" --graph "$GRAPH" --epochs "${FLOW_EPOCHS:-200}" --seed "$SEED" -o "$R/flow.pt" -q
$MOOD fit-mapper "$R/low.h5" --flow "$R/flow.pt" --epochs "${MAPPER_EPOCHS:-100}" --test "$R/medium.h5" \
  --seed "$SEED" -o "$R/world.pt" -q
$MOOD train-policy --world "$R/world.pt" --algo reinforce --episodes "${POLICY_EPISODES:-1500}" \
  --eval-every 100 --seed "$SEED" -o "$R/policy.pt" -q
$MOOD evaluate "$R/policy.pt" --episodes 20 --json "$R/eval.json"
$MOOD report "$R/policy" --data "$R/low.h5" -o "$R/report"
