#!/usr/bin/env bash
# The grid report of BASE's runs with OVERLAY's policy runs in their place: the cells a new preset reran (say
# fast-v2's MOOD-CRL and MOOD-RL, whose worlds changed) beside the runs it reuses (every other method's, whose
# worlds and data it shares), or methods BASE lacks (IQL and TD3+BC run later). BASE and OVERLAY are archived
# experiment folders (scripts/archive_runs.py); every policy run folder of OVERLAY, ENV/rR/SETTING/METHOD/seedK
# (a world's) or ENV/rR/RUN/seedK (Online's and the data-only agents'), replaces BASE's or is added, in a
# temporary copy, and `mood report --grid` writes OUT/results.{md,csv} and the figure; scripts/grid_goals.py
# scores them.
#
#   bash scripts/overlay_grid.sh results/fast results/fast-v2 results/fast-v2/report
#   bash scripts/overlay_grid.sh results/fast results/fast-offline results/fast-offline/report
#   bash scripts/overlay_grid.sh results/fast results/fast-v2 results/fast-offline R   # several overlays, in turn
#   python scripts/grid_goals.py results/fast-v2/report/results.csv
set -euo pipefail
[ $# -ge 3 ] || { echo "error: usage: bash scripts/overlay_grid.sh BASE OVERLAY [OVERLAY ...] OUT" >&2; exit 2; }
cd "$(dirname "$0")/.."
args=("$@")
base=$1 out=${args[-1]} overlays=("${args[@]:1:$#-2}")
MOOD=${MOOD:-.venv/bin/mood --threads 1}
for d in "$base" "${overlays[@]}"; do
  [ -d "$d" ] || { echo "error: $d is not a folder: pass archived experiment folders (scripts/archive_runs.py)" >&2; exit 2; }
done
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cp -r "$base"/. "$tmp"/
for overlay in "${overlays[@]}"; do
  n=0
  while IFS= read -r run; do
    rel=${run#"$overlay"/}
    rm -rf "${tmp:?}/$rel" && mkdir -p "$tmp/$rel" && cp -r "$run"/. "$tmp/$rel"/
    n=$((n + 1))
  done < <(find "$overlay" -mindepth 4 -maxdepth 5 -type d -name "seed*" -path "*/r*/*/seed*" -exec test -f {}/result.json \; -print | sort)
  [ "$n" -gt 0 ] || { echo "error: $overlay holds no policy run ENV/rR/.../seedK with a result.json" >&2; exit 2; }
  echo "$n policy runs of $overlay in place of $base's"
done
$MOOD report --grid "$tmp" -o "$out"
echo "report: $out/results.md"
