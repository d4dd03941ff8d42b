#!/usr/bin/env bash
# The status command for tests/cluster/submit.sh's jobs: prints running, success or failed for a job id.
set -euo pipefail
job=${LOCAL_CLUSTER_DIR:-.snakemake/local-cluster}/$1
finished() { [ -f "$job/exit" ] && { [ "$(cat "$job/exit")" = 0 ] && echo success || echo failed; }; }
alive() {  # the process exists and is not a zombie left unreaped
  local pid
  pid=$(cat "$job/pid")
  kill -0 "$pid" 2>/dev/null && ! { [ -r "/proc/$pid/stat" ] && [ "$(cut -d' ' -f3 "/proc/$pid/stat")" = Z ]; }
}
# exit is written before the process ends, so one that is gone without it was killed
finished || { alive && echo running; } || finished || echo failed
