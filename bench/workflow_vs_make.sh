#!/usr/bin/env bash
# Wall time of the same grid run by the Snakemake workflow (`--cores 2`) and by the make grid it replaced
# (examples/Makefile as of GRID_COMMIT, `make -j2`), each from an empty folder, then the ratio.
#
#   bash bench/workflow_vs_make.sh            # fast preset, InvertedPendulum, reinforce-low, MOOD-CRL and MLP
#
# The grid: collect, both splits, the MOOD-CRL flow, the MOOD-CRL and MLP worlds, 2 REINFORCE runs and the
# report (9 stages). Every stage runs `mood --threads 1`. The workflow runs replicate 0 (data, models and
# policies with seed 0), the make grid its seed 0 on its one data set (seed 0): the same work, so CPU runs give
# both the same results (the table's cells; the workflow's also count one replicate), which the script checks.
# The make grid's policies evaluated on 10 episodes, so the workflow runs with eval_episodes=10 here. The make
# grid's other policy seeds have no counterpart in the workflow, whose replicate R collects its own data.
# The runs stay in $BENCH_DIR (runs/bench-workflow) for a look.
set -euo pipefail
cd "$(dirname "$0")/.."
GRID_COMMIT=${GRID_COMMIT:-d8e2bd4}  # the last examples/Makefile that ran the whole grid
OUT=${BENCH_DIR:-runs/bench-workflow}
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
for method in MOOD-CRL MLP; do
  targets+=("$OUT/make/InvertedPendulum/reinforce-low/$method/seed0.pt")
done

l0=$(load); t0=$(seconds)
make -f "$OUT/grid.mk" -j2 PRESET=fast ROOT="$OUT/make" MOOD="$MOOD" "${targets[@]}" > "$OUT/make.log" 2>&1
make -f "$OUT/grid.mk" PRESET=fast ROOT="$OUT/make" MOOD="$MOOD" report >> "$OUT/make.log" 2>&1
t1=$(seconds); l1=$(load)
.venv/bin/snakemake -s workflow/Snakefile --cores 2 --config preset=fast root="$OUT/workflow" \
  envs=[InvertedPendulum] settings=[reinforce-low] methods=[MOOD-CRL,MLP] "replicates=[0]" eval_episodes=10 \
  > "$OUT/workflow.log" 2>&1
t2=$(seconds); l2=$(load)

python3 - "$OUT" "$t0" "$t1" "$t2" "$l0" "$l1" "$l2" <<'EOF'
import csv
import json
import sys
from pathlib import Path

out, (t0, t1, t2), (l0, l1, l2) = Path(sys.argv[1]), map(float, sys.argv[2:5]), sys.argv[5:8]


def cells(half):
    """results.csv's rows but the replicate count (the make grid has no replicate folders)."""
    with open(out / half / "report" / "results.csv", newline="") as f:
        return [{k: v for k, v in row.items() if k != "replicates"} for row in csv.DictReader(f)]


same = "the same results" if cells("make") == cells("workflow") else f"DIFFERENT results (see {out}/*/report/)"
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
