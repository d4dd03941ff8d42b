#!/usr/bin/env bash
# The baseline of the support box's confirmation on the same data: for each ENV:REPLICATE whose flow worlds
# scripts/state_box_confirm.sh scored, the workflow fits the replicate's MLP world on the low split as the fast
# preset does (snakemake reuses it where it exists) and `mood eval-model` scores it with the same seed, starts
# and horizons on the medium episodes, into ROOT/ENV/rR/box-sweep/mlp/eval-low.json, which
# scripts/state_box_goals.py puts beside the archived baselines (a data set collected on another kind of CPU
# differs in its last bits, so a refitted MLP is the same-data comparison). A finished pair is skipped.
#
#   bash scripts/state_box_baseline.sh runs/fast "Hopper:2 Walker2d:0"
set -euo pipefail
[ $# -eq 2 ] || { echo "error: usage: bash scripts/state_box_baseline.sh ROOT \"ENV:R ...\"" >&2; exit 2; }
cd "$(dirname "$0")/.."
root=$1 pairs=$2
SNAKEMAKE=${SNAKEMAKE:-.venv/bin/snakemake}
MOOD=${MOOD:-.venv/bin/mood --threads 1}
for pair in $pairs; do
  env=${pair%:*} rep=${pair#*:}
  R=$root/$env/r$rep out=$root/$env/r$rep/box-sweep/mlp
  [ -f "$out/eval-low.json" ] && continue
  $SNAKEMAKE -s workflow/Snakefile --cores 1 --nolock --rerun-triggers mtime --config preset=fast "root=$root" -q \
    -- "$R/models/world-mlp-low.pt" "$R/low-episodes.h5" "$R/medium-episodes.h5"
  mkdir -p "$out"
  $MOOD eval-model "MLP=$R/models/world-mlp-low.pt" --data "$R/low-episodes.h5" --other "$R/medium-episodes.h5" \
    --horizons 1,5,10,25,50 --starts 500 --seed "$rep" --json "$out/eval-low.json" -o "$out/eval-low" >/dev/null
  echo "$(date -u +%H:%M:%S) $env r$rep MLP done: $out/eval-low/results.md"
done
