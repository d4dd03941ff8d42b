#!/usr/bin/env bash
# The support box's confirmation: for each ENV:REPLICATE, the workflow fits the replicate's MOOD-CRL and MOOD-RL
# worlds on the low split as the fast preset does (no box; snakemake reuses every stage that exists), then
# scripts/state_box_sweep.sh scores them without a box and with the chosen margin on the medium episodes.
# Each pair is one step: the script stops and resumes cleanly (a finished margin is skipped).
#
#   bash scripts/state_box_confirm.sh runs/fast "InvertedPendulum:2 Hopper:2 Walker2d:0" [MARGINS]
#   python scripts/state_box_table.py runs/fast/Walker2d/r0
set -euo pipefail
cd "$(dirname "$0")/.."
root=$1 pairs=$2 margins=${3:-"off 0.1"}
SNAKEMAKE=${SNAKEMAKE:-.venv/bin/snakemake}
for pair in $pairs; do
  env=${pair%:*} rep=${pair#*:}
  R=$root/$env/r$rep
  $SNAKEMAKE -s workflow/Snakefile --cores 1 --nolock --rerun-triggers mtime --config preset=fast "root=$root" -q \
    -- "$R/models/world-crl-low.pt" "$R/models/world-rl-low.pt" "$R/low-episodes.h5" "$R/medium-episodes.h5"
  bash scripts/state_box_sweep.sh "$root" "$env" "$rep" "$margins"
  echo "$(date -u +%H:%M:%S) $env r$rep done"
done
