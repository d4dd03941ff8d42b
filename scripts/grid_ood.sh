#!/usr/bin/env bash
# The grid OOD experiment for one seed of the models (docs/grid_experiment.md): every (free cell, move) pair of
# the 15x15 grid; CNF, MLP (s' - s) and MLP-next (s') worlds fitted on the states s >= 45 and scored on all of them.
#
#   bash scripts/grid_ood.sh SEED          e.g.  for s in 0 1 2; do bash scripts/grid_ood.sh $s; done
#
# The data (collect seed 0) are shared by every seed: $ROOT/all.h5, seen.h5, unseen.h5 (ROOT=runs/grid-ood);
# the seed's models and `mood grid-errors` report go to $ROOT/seedSEED/. A file that exists is not rebuilt.
# Budgets: the paper's (flow 2000 epochs at batch 64, mapper and MLPs 1000); CNF_TARGET=next fits the flow
# on s' itself instead of the default s' - s (written to $ROOT/seedSEED-next/), FLOW_NOISE=0.01 with
# another training noise than fit-flow's default 0.05 (to $ROOT/seedSEED-noise0.01/).
set -euo pipefail
seed=${1:?usage: grid_ood.sh SEED}
ROOT=${ROOT:-runs/grid-ood}
FLOW_EPOCHS=${GRID_FLOW_EPOCHS:-2000}
MAPPER_EPOCHS=${GRID_MAPPER_EPOCHS:-1000}
CNF_TARGET=${CNF_TARGET:-delta}
FLOW_NOISE=${FLOW_NOISE:-0.05}
MOOD=${MOOD:-.venv/bin/mood}
source "$(dirname "$0")/build_lib.sh"
d=$ROOT/seed$seed$([[ $CNF_TARGET == delta ]] || echo "-$CNF_TARGET")$([[ $FLOW_NOISE == 0.05 ]] || echo "-noise$FLOW_NOISE")
mkdir -p "$d"
build "$ROOT/all.h5" mood collect --env mood/Grid15x15-v0 --exhaustive --seed 0 -q -o "$ROOT/all.h5"
build "$ROOT/seen.h5" mood split "$ROOT/all.h5" --states 45:225 -o "$ROOT/seen.h5"
build "$ROOT/unseen.h5" mood split "$ROOT/all.h5" --states 0:45 -o "$ROOT/unseen.h5"
build "$d/flow.pt" mood fit-flow "$ROOT/seen.h5" --graph graphs/grid.yaml --target "$CNF_TARGET" \
  --noise "$FLOW_NOISE" --epochs "$FLOW_EPOCHS" --batch-size 64 --seed "$seed" --resume -q -o "$d/flow.pt"
build "$d/cnf.pt" mood fit-mapper "$ROOT/seen.h5" --flow "$d/flow.pt" --epochs "$MAPPER_EPOCHS" \
  --test "$ROOT/unseen.h5" --seed "$seed" --resume -q -o "$d/cnf.pt"
build "$d/mlp.pt" mood fit-mapper "$ROOT/seen.h5" --kind mlp --epochs "$MAPPER_EPOCHS" --test "$ROOT/unseen.h5" \
  --seed "$seed" --resume -q -o "$d/mlp.pt"
build "$d/mlp-next.pt" mood fit-mapper "$ROOT/seen.h5" --kind mlp --target next --epochs "$MAPPER_EPOCHS" \
  --test "$ROOT/unseen.h5" --seed "$seed" --resume -q -o "$d/mlp-next.pt"
build "$d/report/grid_errors.csv" mood grid-errors --world "CNF=$d/cnf.pt" --world "MLP=$d/mlp.pt" \
  --world "MLP-next=$d/mlp-next.pt" --baseline MLP --data "$ROOT/all.h5" -o "$d/report"
cat "$d/report/grid_errors.md"
