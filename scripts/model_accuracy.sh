#!/usr/bin/env bash
# Model accuracy out of distribution (docs/model_accuracy.md): per env and data seed, collect, split, fit the
# five world kinds at the fast preset's model budgets and score them with `mood eval-model`.
#
#   bash scripts/model_accuracy.sh ENV SEED [DIRECTIONS]     e.g.  bash scripts/model_accuracy.sh InvertedPendulum 0
#
# ENV is the env's short name (InvertedPendulum, Hopper, Walker2d, HalfCheetah); SEED the collect seed; DIRECTIONS
# the training splits to fit and score ("low" or "low medium"; default: "low medium" on InvertedPendulum and
# Hopper, "low" elsewhere). low -> medium trains on the low split and scores on the medium episodes; medium -> low
# the reverse. Files go to $ROOT/ENV/seedSEED/ (ROOT=runs/accuracy); a file that exists is not rebuilt, so a rerun
# continues. The worlds are named as examples/Makefile names them (models/world-{crl,rl,mlp,mopo}-QUALITY.pt),
# plus world-mlp-next-QUALITY.pt and, with FLOW_TARGETS="delta next", the flows of the other target
# (world-crl-next-QUALITY.pt, world-rl-next-QUALITY.pt) for the comparison of docs/design.md.
#
# Budgets (the fast preset's): flow 100 epochs, mapper and MLP 50, MOPO at most 50; splits of at most 100,000
# rows. Every stage runs on one torch thread; set NICE=10 to run it niced.
set -euo pipefail
env_name=${1:?usage: model_accuracy.sh ENV SEED [DIRECTIONS]}
seed=${2:?usage: model_accuracy.sh ENV SEED [DIRECTIONS]}
case $env_name in
  InvertedPendulum) graph=graphs/inverted_pendulum.yaml; default_dirs="low medium" ;;
  Hopper) graph=graphs/hopper.yaml; default_dirs="low medium" ;;
  Walker2d) graph=graphs/walker.yaml; default_dirs="low" ;;
  HalfCheetah) graph=graphs/halfcheetah.yaml; default_dirs="low" ;;
  *) echo "error: unknown env '$env_name': choose InvertedPendulum, Hopper, Walker2d or HalfCheetah" >&2; exit 2 ;;
esac
dirs=${3:-$default_dirs}
ROOT=${ROOT:-runs/accuracy}
FLOW_EPOCHS=${FLOW_EPOCHS:-100}
MAPPER_EPOCHS=${MAPPER_EPOCHS:-50}
MAX_ROWS=${MAX_ROWS:-100000}
FLOW_TARGETS=${FLOW_TARGETS:-delta}
MOOD=${MOOD:-.venv/bin/mood}
d=$ROOT/$env_name/seed$seed
mkdir -p "$d/models"
source "$(dirname "$0")/build_lib.sh"

build "$d/data.h5" mood collect --env "$env_name-v5" --episodes 3000 --seed "$seed" -q -o "$d/data.h5"
for q in low medium; do
  build "$d/$q.h5" mood split "$d/data.h5" --quality $q --max-rows "$MAX_ROWS" --seed 0 -o "$d/$q.h5"
done
# The scoring splits keep whole episodes (H consecutive steps): the medium split is a subsample of its rows.
build "$d/medium-episodes.h5" mood split "$d/data.h5" --episodes 2000:3000 -o "$d/medium-episodes.h5"

for q in $dirs; do
  if [[ $q == low ]]; then other=medium; score_train=$d/low.h5; score_other=$d/medium-episodes.h5
  else other=low; score_train=$d/medium-episodes.h5; score_other=$d/low.h5; fi
  m=$d/models
  worlds=()
  for t in $FLOW_TARGETS; do
    sfx=$([[ $t == delta ]] && echo "" || echo "-$t")
    build "$m/flow-crl$sfx-$q.pt" mood fit-flow "$d/$q.h5" --graph $graph --target "$t" --epochs "$FLOW_EPOCHS" \
      --resume -q -o "$m/flow-crl$sfx-$q.pt"
    build "$m/flow-rl$sfx-$q.pt" mood fit-flow "$d/$q.h5" --no-graph --target "$t" --epochs "$FLOW_EPOCHS" \
      --resume -q -o "$m/flow-rl$sfx-$q.pt"
    for g in crl rl; do
      build "$m/world-$g$sfx-$q.pt" mood fit-mapper "$d/$q.h5" --flow "$m/flow-$g$sfx-$q.pt" --epochs "$MAPPER_EPOCHS" \
        --test "$d/$other.h5" --resume -q -o "$m/world-$g$sfx-$q.pt"
    done
    label=$([[ $t == delta ]] && echo "" || echo "-$t")
    worlds+=("MOOD-CRL$label=$m/world-crl$sfx-$q.pt" "MOOD-RL$label=$m/world-rl$sfx-$q.pt")
  done
  build "$m/world-mlp-$q.pt" mood fit-mapper "$d/$q.h5" --kind mlp --epochs "$MAPPER_EPOCHS" --test "$d/$other.h5" \
    --resume -q -o "$m/world-mlp-$q.pt"
  build "$m/world-mlp-next-$q.pt" mood fit-mapper "$d/$q.h5" --kind mlp --target next --epochs "$MAPPER_EPOCHS" \
    --test "$d/$other.h5" --resume -q -o "$m/world-mlp-next-$q.pt"
  build "$m/world-mopo-$q.pt" mood fit-mapper "$d/$q.h5" --kind mopo --epochs "$MAPPER_EPOCHS" --test "$d/$other.h5" \
    --resume -q -o "$m/world-mopo-$q.pt"
  worlds+=("MLP=$m/world-mlp-$q.pt" "MLP-next=$m/world-mlp-next-$q.pt" "MOPO=$m/world-mopo-$q.pt")
  build "$d/eval-$q/results.csv" mood eval-model "${worlds[@]}" --data "$score_train" --other "$score_other" \
    --seed "$seed" --json "$d/eval-$q.json" -o "$d/eval-$q"
done
