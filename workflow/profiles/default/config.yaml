# Snakemake applies this profile to every run of workflow/Snakefile (profiles/default beside the Snakefile),
# locally and on a cluster (a --profile's own keys are overridden by these, key by key).
# A training job that failed or was killed leaves its run folder X/ (with resume.pt) beside its missing X.pt;
# the next run starts the job again and mood's --resume continues from there. A snakemake killed outright
# leaves its jobs marked incomplete: rerun them (the same continuation) instead of stopping with an error.
rerun-incomplete: true
# mood writes every output atomically, so a failed job has no partial output to delete.
keep-incomplete: true
# A finished stage is redone when an input is newer or its budget (a rule's params) changed, not when the
# Snakefile's text or the mood command's path changed.
rerun-triggers: [mtime, params, input]
printshellcmds: true
