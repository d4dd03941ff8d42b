# The experiment grid of workflow/Snakefile (env x setting x method x replicate) and its presets: the budgets
# and every option of every method. This file is the one place they are defined: the Snakefile reads it, and
# examples/Makefile reads its presets and env table. Any top-level key can be overridden on the command line, e.g.
#   snakemake -s workflow/Snakefile --cores 2 --config preset=fast envs=[InvertedPendulum] replicates=[0]
# and so can a single key of the chosen preset (`--config flow_epochs=500`, `--config ood_cut=bootstrap`).

preset: paper   # paper, fast or tiny (below)
root: null      # the experiment folder; null: runs/<preset>
archive: null   # where the `archive` rule copies the finished stages' logs; null: results/<preset>
device: cpu     # cpu or cuda for fit-flow, fit-mapper and train-policy; cuda gives each of their jobs one GPU
mood: null      # the mood command; null: the one installed beside snakemake's Python, else `mood` on PATH

# --- the grid's axes -------------------------------------------------------------------------------------------
envs: [InvertedPendulum, Hopper, Walker2d, HalfCheetah]
settings: [reinforce-low, ppo-low, ppo-medium]   # <algorithm>-<data quality>
# MOOD-CRL, MOOD-RL, MOPO and MLP run in every setting; Online once per algorithm (real env, no data);
# OptiDICE, IQL, TD3+BC and CQL once per data quality (model-free, no algorithm)
methods: [Online, MOOD-CRL, MOOD-RL, MOPO, MLP, OptiDICE, IQL, TD3+BC, CQL]
# Independent replicates: replicate R collects its own data set (`mood collect --seed R`) and splits it, fits its
# own flows and worlds and trains its own policies, every stage with --seed R, under ROOT/ENV/rR/. A cell's
# mean and standard error are over its replicates: data, model fits and policy training vary together.
replicates: [0, 1, 2]
# The `eval_model` target scores the five world kinds (MOOD-CRL, MOOD-RL, MLP, MLP-next, MOPO) fitted on the low
# split on the medium split for every env, and those fitted on medium on low for these envs ([] for none).
eval_model_medium: [InvertedPendulum, Hopper]

# Per env: the gymnasium id and the causal graph MOOD-CRL's flow is masked with (MOOD-RL's has none).
env_specs:
  InvertedPendulum: {id: InvertedPendulum-v5, graph: graphs/inverted_pendulum.yaml}
  Hopper: {id: Hopper-v5, graph: graphs/hopper.yaml}
  Walker2d: {id: Walker2d-v5, graph: graphs/walker.yaml}
  HalfCheetah: {id: HalfCheetah-v5, graph: graphs/halfcheetah.yaml}

# --- presets: budgets and method options (docs/results.md states what paper and fast cost) --------------------
# Fixed before the grid runs, so that no option is chosen after looking at real-env returns; every stage's
# config.yaml in its run folder records the options it ran with.
# collect_episodes: episodes `mood collect` records (seed R) for every env and replicate.
# low_episodes / medium_episodes: null splits with `--quality low` (episodes [0, 2000)) and `--quality medium`
#   ([2000, 3000), subsampled to the size of low); START:STOP splits that episode range instead.
# max_rows: each split subsampled to at most this many transitions (null: all).
# flow_epochs: fit-flow (MOOD-CRL, MOOD-RL); mapper_epochs: fit-mapper's G, the MLP and MOPO (an upper bound:
#   MOPO stops early); reinforce_ / ppo_episodes: train-policy's training episodes per algorithm;
#   optidice_episodes: OptiDICE's (10 gradient steps each); evaluate_episodes: `mood evaluate`'s real episodes.
# iql_steps, td3bc_steps, cql_steps: the gradient steps (train-policy --steps) of IQL, TD3+BC and CQL; paper: the
#   algorithms' published 1M; fast: what one thread of a 2-core machine trains in minutes (IQL and TD3+BC about
#   100 steps/s, CQL about 5: docs/benchmarks.md). offline_eval_every: their --eval-every, in episodes of 10
#   gradient steps (paper: every 50,000 steps; fast: every 1,000).
# eval_every, eval_episodes: train-policy evaluates the policy every eval_every training episodes (and at the
#   end) on eval_episodes seeded real-env episodes; a run's final score is the mean of its last 3 evaluations.
# eval_model_horizons, eval_model_starts: `mood eval-model --horizons` and `--starts` (the eval_model target).
# Method options:
#   flow_target: `fit-flow --target` of MOOD-CRL's and MOOD-RL's flows (delta: s' - s; next: s' itself).
#   mlp_target: the MLP baseline's `fit-mapper --kind mlp --target` (delta, or next: the paper's MLP); the
#     eval_model target scores both.
#   logp_quantile: `fit-mapper --logp-quantile` of the flow worlds: c is this quantile of the training tuples'
#     log p (of the score below).
#   ood_cut: train-policy in a world, a step with log p < c ends the episode as a termination (terminal, the
#     paper's eq. (8)) or is truncated with its reward (bootstrap);
#   ood_score: c compares with the tuple's log p (tuple) or with log p(s', r | s, a) (transition; given to the
#     flow worlds, MOOD-CRL and MOOD-RL, only).
#   mopo_penalty: MOPO's reward penalty lambda; optidice_alpha: OptiDICE's divergence weight alpha.
#   world_step: `train-policy --step` and `eval-model --step` (auto: the fused kernels for flow worlds on the CPU;
#     eager: torch, what the paper and fast presets' archived runs used, kept so that they rerun as they ran).
#   state_box: the flow worlds' `fit-mapper --state-box` ("off": none, what the paper and fast presets ran with;
#     a margin: the support box, docs/model_accuracy.md). Quoted: YAML reads a bare off as false.
presets:
  paper:
    collect_episodes: 3000
    low_episodes: null
    medium_episodes: null
    max_rows: null
    flow_epochs: 2000
    mapper_epochs: 1000
    reinforce_episodes: 5000
    ppo_episodes: 3000
    optidice_episodes: 3000
    iql_steps: 1000000
    td3bc_steps: 1000000
    cql_steps: 1000000
    offline_eval_every: 5000
    evaluate_episodes: 20
    eval_every: 100
    eval_episodes: 20
    eval_model_horizons: "1,5,10,25,50"
    eval_model_starts: 500
    flow_target: delta
    mlp_target: delta
    logp_quantile: 0.01
    ood_cut: terminal
    ood_score: tuple
    mopo_penalty: 1.0
    optidice_alpha: 0.1
    world_step: eager
    state_box: "off"
  # The paper's data, each split capped at 100,000 transitions (only HalfCheetah's and Walker2d's are larger);
  # at 600 PPO episodes Online PPO had not learned InvertedPendulum (39), hence 1500.
  fast:
    collect_episodes: 3000
    low_episodes: null
    medium_episodes: null
    max_rows: 100000
    flow_epochs: 100
    mapper_epochs: 50
    reinforce_episodes: 1000
    ppo_episodes: 1500
    optidice_episodes: 600
    iql_steps: 25000
    td3bc_steps: 25000
    cql_steps: 5000
    offline_eval_every: 100
    evaluate_episodes: 20
    eval_every: 100
    eval_episodes: 20
    eval_model_horizons: "1,5,10,25,50"
    eval_model_starts: 500
    flow_target: delta
    mlp_target: delta
    logp_quantile: 0.01
    ood_cut: terminal
    ood_score: tuple
    mopo_penalty: 1.0
    optidice_alpha: 0.1
    world_step: eager
    state_box: "off"
  # fast with the defaults chosen since: the world step auto and the flow worlds' support box of margin 0.1
  # (chosen on InvertedPendulum and Hopper, replicates 0 and 1, by eval-model alone); the same budgets and
  # the other method options.
  fast-v2:
    collect_episodes: 3000
    low_episodes: null
    medium_episodes: null
    max_rows: 100000
    flow_epochs: 100
    mapper_epochs: 50
    reinforce_episodes: 1000
    ppo_episodes: 1500
    optidice_episodes: 600
    iql_steps: 25000
    td3bc_steps: 25000
    cql_steps: 5000
    offline_eval_every: 100
    evaluate_episodes: 20
    eval_every: 100
    eval_episodes: 20
    eval_model_horizons: "1,5,10,25,50"
    eval_model_starts: 500
    flow_target: delta
    mlp_target: delta
    logp_quantile: 0.01
    ood_cut: terminal
    ood_score: tuple
    mopo_penalty: 1.0
    optidice_alpha: 0.1
    world_step: auto
    state_box: "0.1"
  # Seconds per stage, for tests of the workflow itself: its returns mean nothing.
  tiny:
    collect_episodes: 150
    low_episodes: "0:100"
    medium_episodes: "100:150"
    max_rows: null
    flow_epochs: 2
    mapper_epochs: 2
    reinforce_episodes: 20
    ppo_episodes: 20
    optidice_episodes: 20
    iql_steps: 20
    td3bc_steps: 20
    cql_steps: 20
    offline_eval_every: 100
    evaluate_episodes: 5
    eval_every: 100
    eval_episodes: 20
    eval_model_horizons: "1,5"
    eval_model_starts: 50
    flow_target: delta
    mlp_target: delta
    logp_quantile: 0.01
    ood_cut: terminal
    ood_score: tuple
    mopo_penalty: 1.0
    optidice_alpha: 0.1
    world_step: auto
    state_box: auto

# --- per-rule resources: memory (MB) and, for cluster executors, the time limit (minutes) ---------------------
# Estimates for the paper preset's largest env, from its data sizes (HalfCheetah: 3,000,000 collected
# transitions, about 0.6 GB in memory; a 2,000,000-row low set), not measured peaks. A Slurm profile's set-resources overrides any of them; a stage that runs out of time resumes from its
# resume.pt when it is started again (workflow/profiles/slurm retries it).
resources:
  collect: {mem_mb: 4000, runtime: 120}
  split: {mem_mb: 6000, runtime: 30}
  fit_flow: {mem_mb: 8000, runtime: 2880}
  fit_mapper: {mem_mb: 12000, runtime: 2880}
  train_policy: {mem_mb: 4000, runtime: 1440}
  evaluate: {mem_mb: 2000, runtime: 60}
  eval_model: {mem_mb: 8000, runtime: 240}
  report: {mem_mb: 6000, runtime: 30}
