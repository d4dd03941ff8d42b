#!/usr/bin/env bash
# The support box's margin against the flow worlds' open-loop tail, on one replicate of the workflow's grid:
# for each margin, the replicate's MOOD-CRL and MOOD-RL worlds fitted on the low split get that box
# (scripts/with_state_box.py: the weights are the fit's) and `mood eval-model` scores them on the low split's
# and the medium split's episodes, as the workflow's eval_model target does (horizons 1, 5, 10, 25, 50).
#
#   bash scripts/state_box_sweep.sh runs/fast Hopper 0 "off 0 0.1 0.25 0.5 1"
#   python scripts/model_accuracy.py ROOT/ENV/rR/box-sweep --stat diverged   (or read each results.md)
#
# Writes ROOT/ENV/rR/box-sweep/mMARGIN/{world-crl.pt,world-rl.pt,eval-low/,eval-low.json}; a margin whose
# eval-low.json exists is skipped. The replicate's worlds must exist (the workflow's eval_model target).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$1 env=$2 rep=$3 margins=${4:-"off 0 0.1 0.25 0.5 1"}
MOOD=${MOOD:-.venv/bin/mood --threads 1}
PY=${PY:-.venv/bin/python}
R=$root/$env/r$rep
for k in crl rl; do
  [ -f "$R/models/world-$k-low.pt" ] || { echo "error: $R/models/world-$k-low.pt is missing: run the workflow's eval_model target for $env replicate $rep first" >&2; exit 2; }
done
for m in $margins; do
  out=$R/box-sweep/m$m
  [ -f "$out/eval-low.json" ] && continue
  mkdir -p "$out"
  for k in crl rl; do
    if [ "$m" = off ]; then cp "$R/models/world-$k-low.pt" "$out/world-$k.pt"
    else $PY scripts/with_state_box.py "$R/models/world-$k-low.pt" "$R/low.h5" "$m" -o "$out/world-$k.pt"; fi
  done
  $MOOD eval-model "MOOD-CRL=$out/world-crl.pt" "MOOD-RL=$out/world-rl.pt" --data "$R/low-episodes.h5" \
    --other "$R/medium-episodes.h5" --horizons 1,5,10,25,50 --starts 500 --seed "$rep" --json "$out/eval-low.json" \
    -o "$out/eval-low" >/dev/null
  echo "margin $m: $out/eval-low/results.md"
done
