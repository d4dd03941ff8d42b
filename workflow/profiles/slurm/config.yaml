# The grid on a Slurm cluster (snakemake-executor-plugin-slurm): every job is an sbatch job, and snakemake,
# on a login node, submits jobs as their inputs are ready and polls their state. README.md and
# docs/tutorials/cluster.md have the command:
#   snakemake -s workflow/Snakefile --profile workflow/profiles/slurm \
#     --default-resources slurm_account=ACCOUNT slurm_partition=PARTITION --config preset=paper
# Each rule's memory (mem_mb) and time limit (runtime, minutes) come from workflow/config.yaml's `resources`;
# change one here with set-resources, e.g.
#   set-resources:
#     fit_flow: {runtime: 600, slurm_partition: gpu}
# workflow/profiles/default (rerun-incomplete, keep-incomplete, rerun-triggers) applies as well.
executor: slurm
jobs: 100                 # at most this many jobs queued or running at once
latency-wait: 60          # seconds to wait for a finished job's outputs to show on the shared file system
# A job that failed (a time limit, a lost node, out of memory) is submitted again, twice at most; its
# training stage continues from the resume.pt in its run folder, not from the start.
retries: 2
