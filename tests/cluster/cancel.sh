#!/usr/bin/env bash
# The cancel command for tests/cluster/submit.sh's jobs: ends each given job's process group.
set -uo pipefail
for id in "$@"; do
  kill -TERM -- "-$(cat "${LOCAL_CLUSTER_DIR:-.snakemake/local-cluster}/$id/pid")" 2>/dev/null
done
exit 0
