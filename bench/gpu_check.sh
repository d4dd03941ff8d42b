#!/usr/bin/env bash
# GPU smoke check, under 5 minutes on one GPU: every training stage and eval-model with --device cuda on tiny
# data (each must exit 0 and say it ran on cuda), then the world-step table of bench/world_step.py at batch 1
# to 4096 with the worlds on the GPU beside the same table on the CPU.
#
#   bash bench/gpu_check.sh [OUT_DIR]        # default OUT_DIR: ${OUT:-runs/gpu-check}
#   DEVICE=cpu bash bench/gpu_check.sh /tmp/x  # the same stages on the CPU (checks the script without a GPU)
#
# Needs mood installed with a CUDA build of torch (`pip install torch` then `pip install -e .`) in .venv/ or
# the python on PATH (PYTHON=... to choose another); writes OUT_DIR/stages.log, OUT_DIR/world_step_cpu.txt and
# OUT_DIR/world_step_cuda.txt, and prints a summary table.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-${OUT:-runs/gpu-check}}
mkdir -p "$out"
work=$(mktemp -d)
PY=${PYTHON:-$([ -x .venv/bin/python ] && echo .venv/bin/python || echo python)}
MOOD=${MOOD:-$PY -m mood_cli}
DEVICE=${DEVICE:-cuda}
export PYTHONUNBUFFERED=1 MUJOCO_GL=${MUJOCO_GL:-egl}

[ "$DEVICE" = cpu ] || $PY -c 'import torch, sys; ok = torch.cuda.is_available(); print("cuda:", ok, torch.version.cuda,
torch.cuda.get_device_name() if ok else ""); sys.exit(0 if ok else 2)' || {
  echo "error: no CUDA device visible to torch: run this on a GPU machine with a CUDA build of torch" >&2; exit 2; }

t0=$SECONDS
stage() {  # name, then the mood command: its output goes to stages.log; a failure stops the check
  local name=$1; shift
  local s=$SECONDS
  if $MOOD "$@" >>"$out/stages.log" 2>&1; then
    printf '| %-28s | ok | %4d s |\n' "$name" $((SECONDS - s)) | tee -a "$out/summary.md"
  else
    printf '| %-28s | FAILED | %4d s |\n' "$name" $((SECONDS - s)) | tee -a "$out/summary.md"; exit 1
  fi
}
: >"$out/stages.log"
printf '| stage (--device %s) | result | time |\n|---|---|---|\n' "$DEVICE" | tee "$out/summary.md"
stage "collect" collect --env InvertedPendulum-v5 --episodes 60 --seed 0 -q -o "$work/data.h5"
stage "split low" split "$work/data.h5" --episodes 0:40 -o "$work/low.h5"
stage "split medium" split "$work/data.h5" --episodes 40:60 -o "$work/medium.h5"
stage "fit-flow (graph)" fit-flow "$work/low.h5" --graph graphs/inverted_pendulum.yaml --epochs 2 --device $DEVICE -q \
  -o "$work/flow.pt"
stage "fit-flow (no graph)" fit-flow "$work/low.h5" --no-graph --epochs 2 --device $DEVICE -q -o "$work/flow_rl.pt"
stage "fit-mapper flow" fit-mapper "$work/low.h5" --flow "$work/flow.pt" --epochs 2 --device $DEVICE -q \
  -o "$work/world.pt"
stage "fit-mapper mlp" fit-mapper "$work/low.h5" --kind mlp --epochs 2 --device $DEVICE -q -o "$work/mlp.pt"
stage "fit-mapper mopo" fit-mapper "$work/low.h5" --kind mopo --epochs 2 --device $DEVICE -q -o "$work/mopo.pt"
stage "train-policy ppo (world)" train-policy --world "$work/world.pt" --algo ppo --episodes 20 --eval-every 10 \
  --eval-episodes 2 --device $DEVICE -q -o "$work/ppo.pt"
stage "train-policy reinforce (mopo)" train-policy --world "$work/mopo.pt" --algo reinforce --episodes 50 \
  --eval-every 50 --eval-episodes 2 --device $DEVICE -q -o "$work/rf.pt"
stage "train-policy --seeds (world)" train-policy --world "$work/world.pt" --algo ppo --episodes 20 --seeds 0,1 \
  --eval-every 20 --eval-episodes 2 --device $DEVICE -q -o "$work/seeds.pt"
stage "train-policy optidice" train-policy --algo optidice --data "$work/low.h5" --episodes 20 --eval-every 10 \
  --eval-episodes 2 --device $DEVICE -q -o "$work/optidice.pt"
stage "train-policy online" train-policy --env InvertedPendulum-v5 --algo ppo --episodes 20 --eval-every 10 \
  --eval-episodes 2 --device $DEVICE -q -o "$work/online.pt"
stage "evaluate" evaluate "$work/ppo.pt" --episodes 3 --json "$work/eval.json"
stage "eval-model" eval-model "CRL=$work/world.pt" "MLP=$work/mlp.pt" "MOPO=$work/mopo.pt" --data "$work/low.h5" \
  --other "$work/medium.h5" --horizons 1,5 --starts 20 --device $DEVICE -o "$work/eval-model"
stage "counterfactual" counterfactual "$work/world.pt" "$work/low.h5" --actions random --rows 200 --device $DEVICE \
  -o "$work/cf.h5"
# every training stage's run folder says where it ran
if grep -q "device: $DEVICE" "$work"/ppo/config.yaml "$work"/world/config.yaml; then
  echo "run folders record device: $DEVICE"
else
  echo "error: the run folders do not record device: $DEVICE" >&2; exit 1
fi

for dev in cpu $([ "$DEVICE" = cpu ] || echo "$DEVICE"); do
  $PY bench/world_step.py --envs Hopper-v5 --batches 1 10 64 256 1024 4096 --steps auto eager --device "$dev" \
    --workdir "$work/bench" | tee "$out/world_step_$dev.txt"
done
echo "gpu_check: all stages passed in $((SECONDS - t0)) s; tables in $out/world_step_{cpu,cuda}.txt"
