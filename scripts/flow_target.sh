#!/usr/bin/env bash
# The flow's two targets on one workflow replicate: MOOD-CRL's world on s' - s (the replicate's own, --target
# delta) against the same flow and mapper fitted on s' itself (--target next), scored by `mood eval-model` on the
# low split's episodes and the medium split's (docs/model_accuracy.md, "The flow's target on every env").
#
#   bash scripts/flow_target.sh runs/fast Hopper 0 [OUT]      # OUT defaults to ROOT/ENV/rR/target-next
#
# It fits only the next-target flow and world, with the replicate's budgets read from its own delta flow's and
# world's run folders (epochs, seed), so the two differ in the target alone.
set -euo pipefail
if [ $# -lt 3 ]; then echo "usage: bash scripts/flow_target.sh ROOT ENV R [OUT]" >&2; exit 2; fi
ROOT=$1; ENV=$2; R=$3
E=$ROOT/$ENV/r$R
OUT=${4:-$E/target-next}
MOOD=${MOOD:-.venv/bin/mood --threads 1}
PYTHON=${PYTHON:-.venv/bin/python}
for f in low.h5 medium.h5 medium-episodes.h5 models/world-crl-low.pt models/flow-crl-low/config.yaml \
         models/world-crl-low/config.yaml; do
  if [ ! -f "$E/$f" ]; then
    echo "error: $E/$f does not exist: build replicate $R of $ENV first (snakemake ... $E/eval-low.json)" >&2
    exit 2
  fi
done
settings=$("$PYTHON" - "$E" <<'PY'
import sys, yaml
e = sys.argv[1]
flow = yaml.safe_load(open(f"{e}/models/flow-crl-low/config.yaml"))
world = yaml.safe_load(open(f"{e}/models/world-crl-low/config.yaml"))
if flow["target"] != "delta":
    print(f"error: {e}/models/flow-crl-low.pt is not the delta-target flow: compare with a delta replicate",
          file=sys.stderr)
    sys.exit(2)
print(flow["graph"], flow["epochs"], world["epochs"], world["logp_quantile"])
PY
) || exit 2
read -r GRAPH FLOW_EPOCHS MAPPER_EPOCHS QUANTILE <<< "$settings"
mkdir -p "$OUT"
[ -f "$OUT/flow-crl-next-low.pt" ] || $MOOD fit-flow "$E/low.h5" --graph "$GRAPH" --target next --epochs "$FLOW_EPOCHS" \
  --seed "$R" --resume -q -o "$OUT/flow-crl-next-low.pt"
[ -f "$OUT/world-crl-next-low.pt" ] || $MOOD fit-mapper "$E/low.h5" --flow "$OUT/flow-crl-next-low.pt" \
  --logp-quantile "$QUANTILE" --epochs "$MAPPER_EPOCHS" --test "$E/medium.h5" --seed "$R" --resume -q \
  -o "$OUT/world-crl-next-low.pt"
data=$E/low-episodes.h5; [ -f "$data" ] || data=$E/low.h5
$MOOD eval-model "MOOD-CRL=$E/models/world-crl-low.pt" "MOOD-CRL-next=$OUT/world-crl-next-low.pt" \
  --data "$data" --other "$E/medium-episodes.h5" --horizons 1,5,10,25,50 --starts 500 --seed "$R" \
  --json "$OUT/eval.json" -o "$OUT/eval"
