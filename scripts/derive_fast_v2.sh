#!/usr/bin/env bash
# The fast-v2 preset's experiment folder from a fast one, without refitting what the two presets share.
#
# fast-v2 differs from fast only in the flow worlds' support box (fit-mapper --state-box 0.1) and the world
# step of train-policy and eval-model (auto). Every stage up to the worlds runs with the same options, and the
# box is a function of the training split that fit-mapper adds after the fit (the weights, the threshold c and
# the termination rule never see it), so a fast-v2 flow world is the fast world with the box added:
# scripts/with_state_box.py, which records that it did so in the world's provenance. Data, splits and flows
# are hard-linked (with their run folders' logs); the policies, which do depend on the box, are then trained
# by the workflow as usual:
#
#   bash scripts/derive_fast_v2.sh runs/fast runs/fast-v2 "InvertedPendulum:0 Hopper:0" [QUALITIES]
#   snakemake -s workflow/Snakefile --cores 2 --config preset=fast-v2 root=runs/fast-v2 -- \
#     runs/fast-v2/Hopper/r0/reinforce-low/MOOD-CRL/seed0.pt
#
# The source replicate's low (or QUALITIES') MOOD-CRL and MOOD-RL worlds must exist; a world already derived is
# kept. The margin is the fast-v2 preset's (workflow/config.yaml).
set -euo pipefail
cd "$(dirname "$0")/.."
src=$1 dst=$2 pairs=$3 qualities=${4:-low}
PY=${PY:-.venv/bin/python}
margin=$($PY -c "import yaml; print(yaml.safe_load(open('workflow/config.yaml'))['presets']['fast-v2']['state_box'])")
for pair in $pairs; do
  env=${pair%:*} rep=${pair#*:}
  S=$src/$env/r$rep D=$dst/$env/r$rep
  mkdir -p "$D/models"
  for f in data.h5 low.h5 medium.h5 low-episodes.h5 medium-episodes.h5 splits.json; do
    [ -e "$S/$f" ] && [ ! -e "$D/$f" ] && ln "$S/$f" "$D/$f"
  done
  [ -d "$S/data" ] && [ ! -e "$D/data" ] && cp -al "$S/data" "$D/data"
  for q in $qualities; do
    for k in crl rl; do
      [ -f "$S/models/world-$k-$q.pt" ] || { echo "error: $S/models/world-$k-$q.pt is missing: fit it first" >&2; exit 2; }
      [ -e "$D/models/flow-$k-$q.pt" ] || ln "$S/models/flow-$k-$q.pt" "$D/models/flow-$k-$q.pt"
      for run in flow-$k-$q world-$k-$q; do
        [ -d "$S/models/$run" ] && [ ! -e "$D/models/$run" ] && cp -al "$S/models/$run" "$D/models/$run"
      done
      [ -e "$D/models/world-$k-$q.pt" ] || $PY scripts/with_state_box.py "$S/models/world-$k-$q.pt" "$S/$q.h5" \
        "$margin" -o "$D/models/world-$k-$q.pt"
    done
  done
  echo "$D: data, splits and flows linked; MOOD-CRL and MOOD-RL worlds ($qualities) boxed at margin $margin"
done
