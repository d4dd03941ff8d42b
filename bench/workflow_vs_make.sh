#!/usr/bin/env bash
# Wall time of the same grid run by the Snakemake workflow (`--cores 2`) and by the make grid it replaced
# (examples/Makefile as of GRID_COMMIT, `make -j2`), each from an empty folder, then the ratio.
#
#   bash bench/workflow_vs_make.sh            # fast preset, InvertedPendulum, reinforce-low, MOOD-CRL and MLP, seeds 0 1
#
# The grid: collect, both splits, the MOOD-CRL flow, the MOOD-CRL and MLP worlds, 4 REINFORCE runs and the
# report (11 stages). Every stage runs `mood --threads 1`. CPU runs with the same seeds give both the same
# results table, which the script checks. The runs stay in $BENCH_DIR (runs/bench-workflow) for a look.
set -euo pipefail
cd "$(dirname "$0")/.."
GRID_COMMIT=${GRID_COMMIT:-d8e2bd4}  # the last examples/Makefile that ran the whole grid
OUT=${BENCH_DIR:-runs/bench-workflow}
SEEDS=${SEEDS:-0 1}
MOOD=".venv/bin/mood --threads 1"

rm -rf "$OUT"
mkdir -p "$OUT"
git show "$GRID_COMMIT:examples/Makefile" > "$OUT/grid.mk" || {
  echo "error: this checkout has no commit $GRID_COMMIT (a shallow clone?): fetch the history or set GRID_COMMIT" >&2
  exit 2
}
seconds() { date +%s.%N; }
load() { cut -d' ' -f1 /proc/loadavg 2>/dev/null || echo -; }
targets=()
for seed in $SEEDS; do
  for method in MOOD-CRL MLP; do
    targets+=("$OUT/make/InvertedPendulum/reinforce-low/$method/seed$seed.pt")
  done
done

l0=$(load); t0=$(seconds)
make -f "$OUT/grid.mk" -j2 PRESET=fast ROOT="$OUT/make" MOOD="$MOOD" "${targets[@]}" > "$OUT/make.log" 2>&1
make -f "$OUT/grid.mk" PRESET=fast ROOT="$OUT/make" MOOD="$MOOD" report >> "$OUT/make.log" 2>&1
t1=$(seconds); l1=$(load)
.venv/bin/snakemake -s workflow/Snakefile --cores 2 --config preset=fast root="$OUT/workflow" \
  envs=[InvertedPendulum] settings=[reinforce-low] methods=[MOOD-CRL,MLP] "seeds=[${SEEDS// /,}]" \
  > "$OUT/workflow.log" 2>&1
t2=$(seconds); l2=$(load)

cmp -s <(grep -v "^$" "$OUT/make/report/results.csv") <(grep -v "^$" "$OUT/workflow/report/results.csv") \
  && same="the same results.csv" || same="DIFFERENT results.csv (see $OUT/*/report/)"
python3 - "$OUT" "$t0" "$t1" "$t2" "$l0" "$l1" "$l2" "$same" <<'EOF'
import json
import sys
from pathlib import Path

out, (t0, t1, t2), (l0, l1, l2), same = Path(sys.argv[1]), map(float, sys.argv[2:5]), sys.argv[5:8], sys.argv[8]
# the stages' own time (result.json's wall_s: collect, fits, policies): on a shared machine it moves with the
# load, so wall / stages compares the two orchestrations with that drift divided out
stages = {half: sum(json.loads(p.read_text())["wall_s"] for p in (out / half).rglob("result.json"))
          for half in ("make", "workflow")}
make, wf = t1 - t0, t2 - t1
print(f"make -j2:             {make:7.1f} s wall, stages {stages['make']:7.1f} s, load average {l0} -> {l1}")
print(f"snakemake --cores 2:  {wf:7.1f} s wall, stages {stages['workflow']:7.1f} s, load average {l1} -> {l2}")
print(f"workflow / make:      {wf / make:7.3f} wall, {(wf / stages['workflow']) / (make / stages['make']):.3f} "
      f"wall per stage-second   ({same})")
EOF
