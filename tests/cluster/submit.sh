#!/usr/bin/env bash
# A cluster's submit command (sbatch, qsub) stood in for on one machine, for Snakemake's generic cluster
# executor: the job script runs as a background process in a session of its own, and the job id is printed.
#   snakemake ... --executor cluster-generic --cluster-generic-submit-cmd "bash tests/cluster/submit.sh" \
#     --cluster-generic-status-cmd "bash tests/cluster/status.sh" --cluster-generic-cancel-cmd tests/cluster/cancel.sh
# Each job is a folder under $LOCAL_CLUSTER_DIR (default .snakemake/local-cluster, from the directory
# snakemake runs in): the job script as submitted, its pid, its log, and exit, its exit status once it ends.
set -euo pipefail
base=${LOCAL_CLUSTER_DIR:-.snakemake/local-cluster}
mkdir -p "$base"
job=$(mktemp -d "$base/job.XXXXXX")
cp "$1" "$job/jobscript.sh"  # as a batch system does: later changes to the file do not reach the job
setsid bash -c 'bash "$1/jobscript.sh" > "$1/log" 2>&1; echo $? > "$1/exit.tmp"; mv "$1/exit.tmp" "$1/exit"' \
  job "$job" < /dev/null > /dev/null 2>&1 &
echo $! > "$job/pid"
basename "$job"
