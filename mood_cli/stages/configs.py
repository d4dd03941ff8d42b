"""Every stage's config: the one place where an option, its default and its help text live.

Each field is one option of the stage's subcommand (``mood collect``, ``mood fit-flow``, ...); the command
line is generated from these dataclasses (:mod:`mood_cli.cli.options` documents the metadata keys),
and Python code builds the same configs by keyword. The module imports no torch, so ``mood --help``
stays fast. Options of ``train-policy`` that set an algorithm's hyper-parameter default to None,
meaning that algorithm's own default (:mod:`mood_cli.agents.configs`), and apply only to the
algorithms that have that hyper-parameter.
"""

from __future__ import annotations

from dataclasses import Field, dataclass, field, fields
from typing import Any

from mood_cli.agents.configs import ALGO_CONFIGS, OFFLINE_ALGOS
from mood_cli.core.config import default_of, format_sizes, parse_label_path

__all__ = [
    "CollectConfig", "SplitConfig", "FitFlowConfig", "FitMapperConfig", "TrainPolicyConfig", "EvaluateConfig",
    "ReportConfig", "GridErrorsConfig", "CounterfactualConfig", "GridCounterfactualConfig", "EvalModelConfig",
    "STAGE_CONFIGS", "agent_field", "parse_world_spec",
]

parse_world_spec = parse_label_path  # grid-errors' --world LABEL=PATH

SEED_HELP = "Random seed; the same seed gives the same result on CPU."
DEVICE_HELP = "cpu, cuda or auto (CUDA when a GPU is visible)."
QUIET = {"help": "No progress bar.", "flags": ("--quiet", "-q")}
RESUME = {"help": "Continue a killed run from its run folder's resume.pt (same options); starts fresh when "
                  "there is none.", "flags": ("--resume",)}
OUTPUT = {"help": "Output file.", "flags": ("-o", "--output"), "path": True}
CHECKPOINT_EVERY = "Write resume.pt every N epochs (0: never)."
ACTIVATION = "Activation: tanh, relu, elu, leaky_relu or silu."
STEP_HELP = ("How a world's step runs: auto (the fastest correct one: a flow world's numba kernels up to 32 "
             "rows a call on the CPU, else eager torch), eager, fused (the kernels; needs numba) or compiled "
             "(torch.compile: ~10 s of compiling per batch size, a C++ compiler). Recorded as step_used in "
             "config.yaml.")
ENV_MODULE = {"help": "Import this module first (it registers your env with gymnasium): the same as --env "
                      "MODULE:EnvId, or alone, the module an input's recorded MODULE:EnvId needs (mood imports no "
                      "module a file names unless you name it)."}


def _shown(value: Any) -> str:
    return format_sizes(value) if isinstance(value, tuple) else f"{value:g}" if isinstance(value, float) else str(value)


def agent_field(name: str, help: str | None = None, **metadata: Any) -> Any:
    """A train-policy option that overrides the hyper-parameter ``name`` of every algorithm that has one.

    Its default is None (each algorithm's own default, listed in the help), it applies only to those
    algorithms (``only``), and it sets their config field ``name`` (``sets``).
    """
    owners = {algo: f for algo, cls in ALGO_CONFIGS.items() for f in fields(cls) if f.name == name}
    first: Field = next(iter(owners.values()))
    defaults = {algo: _shown(default_of(f)) for algo, f in owners.items()}
    if len(set(defaults.values())) == 1 and len(owners) == len(ALGO_CONFIGS):
        shown = f"default {next(iter(defaults.values()))}"
    else:
        shown = "default " + ", ".join(f"{algo} {d}" for algo, d in defaults.items())
    meta: dict[str, Any] = {"help": f"{help or first.metadata['help'].rstrip('.')} ({shown}).", "sets": name}
    if len(owners) < len(ALGO_CONFIGS):
        meta["only"] = {"algo": tuple(owners)}
    if isinstance(default_of(first), tuple):
        meta["parse"] = "sizes"
    return field(default=None, metadata={**meta, **metadata})


@dataclass
class CollectConfig:
    env: str = field(metadata={"help": "Gymnasium env id with Box spaces, e.g. InvertedPendulum-v5, Ant-v5, "
                                       "Pendulum-v1, or your own as MODULE:EnvId."})
    episodes: int = field(default=3000, metadata={"help": "Episodes the online REINFORCE collector plays."})
    output: str = field(default="data.h5", metadata=OUTPUT)
    seed: int = field(default=0, metadata={"help": SEED_HELP})
    lr: float = field(default=3e-4, metadata={"help": "Collector learning rate (sets how fast data quality rises)."})
    gamma: float = field(default=0.99, metadata={"help": "Collector discount factor gamma."})
    batch_episodes: int = field(default=16, metadata={"help": "Episodes played side by side per update."})
    episodes_per_update: int = field(default=16, metadata={"help": "Episodes per policy update."})
    quiet: bool = field(default=False, metadata=QUIET)
    exhaustive: bool = field(default=False, metadata={
        "help": "mood/Grid15x15-v0 only: every (free cell, move) pair once, no agent.", "flags": ("--exhaustive",)})
    env_module: str | None = field(default=None, metadata=ENV_MODULE)


@dataclass
class SplitConfig:
    data: str = field(metadata={"help": "Data set: an HDF5 file from `mood collect` or D4RL, or a Minari data set "
                                        "folder.", "argument": True, "path": True})
    output: str = field(metadata=OUTPUT)
    quality: str | None = field(default=None, metadata={
        "help": "low: episodes [0, 2000); medium: [2000, 3000) subsampled to the size of low."})
    episodes: str | None = field(default=None, metadata={"help": "Any episode range START:STOP."})
    max_rows: int | None = field(default=None, metadata={"help": "Subsample to at most this many transitions."})
    seed: int = field(default=0, metadata={"help": SEED_HELP})
    states: str | None = field(default=None, metadata={
        "help": "State-index range START:STOP (the grid's cell), e.g. 45:225."})
    env: str | None = field(default=None, metadata={
        "help": "Stamp this env id into a data set that names none (e.g. a D4RL file); checked against its "
                "dimensions."})
    env_module: str | None = field(default=None, metadata=ENV_MODULE)


@dataclass
class FitFlowConfig:
    data: str = field(metadata={"help": "Training data set: an HDF5 file or a Minari data set folder.",
                                "argument": True, "path": True})
    output: str = field(default="flow.pt", metadata=OUTPUT)
    graph: str | None = field(default=None, metadata={"help": "Causal graph YAML (graphs/*.yaml).", "path": True})
    epochs: int = field(default=2000, metadata={"help": "Passes over the data (paper: 2000)."})
    transforms: int = field(default=5, metadata={"help": "Autoregressive transforms (paper: 5)."})
    hidden: tuple[int, ...] = field(default=(64, 64, 64), metadata={
        "help": "Conditioner layer sizes (paper: 64,64,64).", "parse": "sizes"})
    activation: str = field(default="elu", metadata={"help": ACTIVATION})
    lr: float = field(default=1e-4, metadata={"help": "Adam learning rate (paper: 1e-4)."})
    weight_decay: float = field(default=1e-5, metadata={"help": "L2 weight regularisation."})
    batch_size: int = field(default=1024, metadata={"help": "Minibatch size."})
    noise: float = field(default=0.05, metadata={"help": "Std of the Gaussian noise added to standardised tuples."})
    holdout: float = field(default=0.1, metadata={"help": "Fraction of tuples held out for the log-likelihood."})
    seed: int = field(default=0, metadata={"help": SEED_HELP})
    device: str = field(default="auto", metadata={"help": DEVICE_HELP})
    quiet: bool = field(default=False, metadata=QUIET)
    eval_rows: int = field(default=4096, metadata={"help": "Tuples the per-epoch log-likelihood is measured on."})
    checkpoint_every: int = field(default=50, metadata={"help": CHECKPOINT_EVERY})
    resume: bool = field(default=False, metadata=RESUME)
    no_graph: bool = field(default=False, metadata={
        "help": "Fit the flow without a causal graph (the MOOD-RL baseline; see --order).", "flags": ("--no-graph",)})
    target: str = field(default="delta", metadata={  # docs/design.md has the measurement behind the default
        "help": "What the flow models of the next state: delta (s' - s, sheared inside the flow; log p is "
                "unchanged) or next (s' itself)."})
    order: str | None = field(default=None, metadata={
        "help": "Without a graph: complete (the complete time-ordered DAG, default: MOOD-RL) or alternating "
                "(no mask, layers alternate the variable order; an ablation)."})
    min_slope: float = field(default=1e-3, metadata={
        "help": "Each affine layer's smallest slope (zuko's default 1e-3): its log-scale is soft-bounded to "
                "+-log(1/min_slope), so its inverse multiplies a deviation by at most 1/min_slope."})


@dataclass
class FitMapperConfig:
    data: str = field(metadata={"help": "Training data set (--kind flow: the flow's own).", "argument": True,
                                "path": True})
    output: str = field(default="world.pt", metadata=OUTPUT)
    flow: str | None = field(default=None, metadata={
        "help": "Flow checkpoint from `mood fit-flow` (--kind flow).", "path": True})
    kind: str = field(default="flow", metadata={"help": "flow (MOOD-CRL / MOOD-RL), mlp or mopo."})
    test: str | None = field(default=None, metadata={
        "help": "A second data set to report one-step errors on.", "path": True})
    epochs: int = field(default=1000, metadata={"help": "Passes over the data (paper: 1000; mopo: the maximum)."})
    hidden: tuple[int, ...] = field(default=(512, 512, 512, 512), metadata={
        "help": "Layer sizes of G or the MLP.", "parse": "sizes", "only": {"kind": ("flow", "mlp")}})
    activation: str = field(default="leaky_relu", metadata={"help": ACTIVATION, "only": {"kind": ("flow", "mlp")}})
    lr: float = field(default=1e-4, metadata={"help": "Adam learning rate (paper: 1e-4)."})
    weight_decay: float = field(default=1e-5, metadata={"help": "L2 weight regularisation."})
    batch_size: int = field(default=1024, metadata={"help": "Minibatch size."})
    logp_quantile: float = field(default=0.01, metadata={
        "help": "Default truncation threshold c: this quantile of the training tuples' log-likelihood.",
        "only": {"kind": ("flow",)}})
    mopo_arch: str = field(default="published", metadata={
        "help": "MOPO ensemble: published (7 x 4x200 swish, 5 elites) or paper (1 x 4x512 ELU).",
        "only": {"kind": ("mopo",)}})
    mopo_penalty: float = field(default=1.0, metadata={"help": "MOPO reward penalty lambda.",
                                                       "only": {"kind": ("mopo",)}})
    error_rows: int = field(default=20_000, metadata={"help": "Transitions the one-step errors are measured on."})
    checkpoint_every: int = field(default=50, metadata={"help": CHECKPOINT_EVERY})
    resume: bool = field(default=False, metadata=RESUME)
    seed: int = field(default=0, metadata={"help": SEED_HELP})
    device: str = field(default="auto", metadata={"help": DEVICE_HELP})
    quiet: bool = field(default=False, metadata=QUIET)
    env: str | None = field(default=None, metadata={
        "help": "Env id, where the data set names none (e.g. a D4RL file); MODULE:EnvId for your own."})
    env_module: str | None = field(default=None, metadata=ENV_MODULE)
    env_spec: str | None = field(default=None, metadata={
        "help": "Env spec YAML: variable names, termination ranges and time limit of an env mood does not know.",
        "path": True})
    termination: str = field(default="auto", metadata={
        "help": "auto: the built-in or --env-spec rule, else one learned from the data's terminals; "
                "learn: always learn it (to measure it against a known rule)."})
    termination_epochs: int = field(default=150, metadata={"help": "Epochs of the learned termination classifier."})
    state_box: str = field(default="auto", metadata={
        "help": "Support box: a predicted next state outside the training split's range of next states, widened "
                "on each side by this fraction of the range, is cut as out of distribution (a number such as 0.5; "
                "off: no box; auto: 0.1 for flow worlds, off for mlp and mopo; docs/model_accuracy.md)."})
    target: str | None = field(default=None, metadata={
        "help": "What the MLP regresses of the next state: delta (s' - s, default) or next (s' itself, the "
                "paper's MLP). A flow world takes its target from `mood fit-flow --target`; MOPO predicts s' - s.",
        "only": {"kind": ("mlp",)}})


@dataclass
class TrainPolicyConfig:
    output: str = field(default="policy.pt", metadata=OUTPUT)
    world: str | None = field(default=None, metadata={
        "help": "World checkpoint (offline training in the model).", "path": True})
    env: str | None = field(default=None, metadata={
        "help": "Train online in this real env instead (Online); with --data, the env of a data set "
                "that names none."})
    data: str | None = field(default=None, metadata={
        "help": "Data set for --algo optidice, iql, td3bc or cql (model-free, offline).", "path": True})
    algo: str = field(default="reinforce", metadata={
        "help": "reinforce, ppo (in a --world or --env), optidice, iql, td3bc or cql (from --data)."})
    episodes: int = field(default=5000, metadata={
        "help": "Training episodes (paper: REINFORCE 5000, PPO 3000); from --data, an episode is "
                "--steps-per-episode gradient steps."})
    seed: int = field(default=0, metadata={"help": SEED_HELP})
    seeds: tuple[int, ...] | None = field(default=None, metadata={
        "help": "Train these seeds in one process instead of --seed, e.g. 0,1,2: seed k writes what --seed k "
                "-o FOLDER/seedk.pt writes, FOLDER being -o without its suffix (-o runs/ip/crl.pt: "
                "runs/ip/crl/seed0.pt and the run folder runs/ip/crl/seed0/). In a world model the seeds' episodes "
                "share one batched model step (equal to --seed k's up to float rounding, docs/design.md); Online "
                "and OptiDICE train them one after another.", "parse": "seeds"})
    lr: float | None = agent_field("lr", "Policy learning rate (IQL, TD3+BC: every network's)")
    batch_episodes: int | None = agent_field("batch_episodes", "Episodes per rollout batch")
    eval_every: int = field(default=100, metadata={
        "help": "Evaluate in the real env every N episodes (from --data: every N x --steps-per-episode gradient "
                "steps)."})
    eval_episodes: int = field(default=10, metadata={"help": "Real-env episodes per evaluation."})
    logp_threshold: float | None = field(default=None, metadata={
        "help": "Truncate a model episode when log p < c (default: the world's stored c)."})
    max_steps: int | None = field(default=None, metadata={"help": "Model episode time limit (default: the env's)."})
    alpha: float | None = agent_field("alpha", "OptiDICE's divergence weight alpha")
    device: str = field(default="auto", metadata={"help": DEVICE_HELP})
    quiet: bool = field(default=False, metadata=QUIET)
    resume: bool = field(default=False, metadata=RESUME)
    setting: str | None = field(default=None, metadata={
        "help": "A label recorded in config.yaml for `mood report --grid`, e.g. ppo-low, online-ppo, optidice-low."})
    ood_cut: str | None = field(default=None, metadata={
        "help": "In a model, a step with log p < c: terminal (default, the paper: the episode ends there, no "
                "reward for the rejected step, no bootstrap) or bootstrap (the step keeps its reward and the "
                "episode is truncated, PPO bootstrapping from the rejected state)."})
    ood_score: str | None = field(default=None, metadata={
        "help": "The score compared with c: tuple (default, the paper: log p(s, a, s', r)) or transition "
                "(log p(s', r | s, a)); c is the world's threshold for that score unless --logp-threshold."})
    ood_bootstrap: bool | None = field(default=None, metadata={
        "help": "Deprecated, PPO: the same as --ood-cut bootstrap (--ood-bootstrap) or --ood-cut terminal "
                "(--ood-terminal).", "flags": ("--ood-bootstrap/--ood-terminal",), "sets": "ood_bootstrap",
        "only": {"algo": ("ppo",)}})
    gamma: float | None = agent_field("gamma")
    hidden: tuple[int, ...] | None = agent_field(
        "hidden", "Layer sizes: the policy's (PPO: and the critic's; OptiDICE: its nu and e networks')")
    max_grad_norm: float | None = agent_field("max_grad_norm")
    critic_lr: float | None = agent_field("critic_lr", "Critic learning rate (PPO, CQL)")
    gae_lambda: float | None = agent_field("gae_lambda", "PPO's GAE lambda")
    ppo_clip: float | None = agent_field("clip", "PPO's clip range epsilon")
    ppo_epochs: int | None = agent_field("epochs", "PPO's SGD passes over each batch")
    minibatch_size: int | None = agent_field("minibatch_size", "PPO's steps per minibatch")
    episodes_per_update: int | None = agent_field("episodes_per_update", "REINFORCE's episodes per policy step")
    batch_size: int | None = agent_field("batch_size", "Transitions per gradient step (from --data)")
    reward_scale: float | None = agent_field("reward_scale", "OptiDICE's scale of the standardised rewards")
    steps_per_episode: int | None = agent_field("steps_per_episode", "Gradient steps per 'episode' (from --data)")
    steps: int | None = field(default=None, metadata={
        "help": "From --data: the budget in gradient steps instead of --episodes, N / --steps-per-episode "
                "episodes (N a multiple of it); --eval-every still counts episodes.", "only": {"algo": OFFLINE_ALGOS}})
    tau: float | None = agent_field("tau", "Polyak rate of the target networks")
    expectile: float | None = agent_field("expectile", "IQL's expectile tau of the value regression")
    temperature: float | None = agent_field("temperature", "IQL's inverse temperature beta of the advantage weights")
    max_weight: float | None = agent_field("max_weight", "IQL's clip of the advantage weights exp(beta A)")
    return_scale: float | None = agent_field(
        "return_scale", "IQL's reward scale: rewards times this over (max - min) of the data's episode returns")
    td3_alpha: float | None = agent_field("td3_alpha", "TD3+BC's alpha of lambda = alpha / mean |Q|")
    policy_noise: float | None = agent_field("policy_noise", "TD3+BC's std of the target policy's smoothing noise")
    noise_clip: float | None = agent_field("noise_clip", "TD3+BC's clip of the smoothing noise")
    policy_delay: int | None = agent_field("policy_delay", "TD3+BC's critic steps per actor step")
    cql_weight: float | None = agent_field("cql_weight", "CQL's weight alpha of the conservative (min-Q) term")
    cql_actions: int | None = agent_field("cql_actions", "CQL's actions sampled per source (uniform, pi(s), pi(s'))")
    cql_temperature: float | None = agent_field("cql_temperature", "CQL's temperature of the logsumexp")
    tensorboard: bool = field(default=False, metadata={
        "help": "Also write metrics.csv's scalars as TensorBoard event files in the run folder (needs the "
                "optional tensorboard extra of the package, or pip install tensorboard).", "flags": ("--tensorboard",)})
    env_module: str | None = field(default=None, metadata=ENV_MODULE)
    step: str = field(default="auto", metadata={"help": STEP_HELP})
    compile: bool = field(default=False, metadata={
        "help": "Deprecated: the same as --step compiled.", "flags": ("--compile",)})
    fused: bool = field(default=False, metadata={"help": "Deprecated: the same as --step fused.",
                                                 "flags": ("--fused",)})


@dataclass
class EvaluateConfig:
    policy: str | None = field(default=None, metadata={
        "help": "Policy checkpoint from `mood train-policy`.", "argument": True, "path": True})
    env: str | None = field(default=None, metadata={"help": "Env id (default: the policy's own)."})
    episodes: int = field(default=20, metadata={"help": "Seeded evaluation episodes."})
    seed: int = field(default=0, metadata={"help": SEED_HELP})
    random: bool = field(default=False, metadata={"help": "Evaluate a uniform random policy.",
                                                  "flags": ("--random",)})
    stochastic: bool = field(default=False, metadata={"help": "Sample actions instead of the mean.",
                                                      "flags": ("--stochastic",)})
    json: str | None = field(default=None, metadata={"help": "Also write the result as JSON.", "flags": ("--json",),
                                                     "path": True})
    env_module: str | None = field(default=None, metadata=ENV_MODULE)


@dataclass
class ReportConfig:
    runs: list[str] = field(default_factory=list, metadata={
        "help": "Run folders of `mood train-policy`.", "argument": True, "path": True})
    output: str = field(default="report", metadata={**OUTPUT, "help": "Report folder."})
    data: str | None = field(default=None, metadata={"help": "Training data set, for the top-10% line.",
                                                     "path": True})
    random_episodes: int = field(default=20, metadata={"help": "Episodes for the random-policy row (0: skip)."})
    grid: str | None = field(default=None, metadata={
        "help": "Instead of RUNS: an experiment folder of workflow/Snakefile (runs/PRESET) or examples/Makefile, "
                "or its archive of logs (scripts/archive_runs.py, the workflow's `archive` target); draws the "
                "paper's figure and table, and lists every counted run in runs.csv.",
        "path": True})
    env_module: str | None = field(default=None, metadata=ENV_MODULE)


@dataclass
class GridErrorsConfig:
    """``worlds``: (label, world checkpoint) pairs; the ratio column divides by ``baseline``'s errors."""

    worlds: list[tuple[str, str]] = field(metadata={
        "help": "LABEL=WORLD.pt of `mood fit-mapper` (any --kind); repeat it, e.g. --world CNF=world.pt "
                "--world MLP=mlp.pt.", "flags": ("--world",), "multiple": True, "parse": "label_path",
        "metavar": "LABEL=PATH"})
    data: str = field(metadata={"help": "The grid's exhaustive data set (`mood collect --exhaustive`).",
                                "path": True})
    output: str = field(default="grid-errors", metadata={**OUTPUT, "help": "Output folder."})
    baseline: str | None = field(default=None, metadata={
        "help": "Label the ratio divides by (default: the last --world)."})


@dataclass
class CounterfactualConfig:
    """``do``: (name, value) pairs of ``--do NAME=VALUE``; ``actions``: a source name or POLICY.pt."""

    world: str = field(metadata={"help": "World checkpoint of `mood fit-mapper` (any --kind).", "argument": True,
                                 "path": True})
    data: str = field(metadata={"help": "Data set whose rows are the factual transitions.", "argument": True,
                                "path": True})
    output: str = field(default="counterfactual.h5", metadata={**OUTPUT, "help": "Output HDF5 file."})
    query: str = field(default="counterfactual", metadata={
        "help": "counterfactual (abduction from the factual row; flow worlds) or interventional (the world's "
                "prediction from (s*, a*); every world)."})
    actions: str = field(default="data", metadata={
        "help": "The alternative action of each row: data (its own: the identity intervention), random "
                "(uniform in the bounds), shuffled (another row's), zero, or a policy checkpoint POLICY.pt."})
    do: list[tuple[str, float]] = field(default_factory=list, metadata={
        "help": "NAME=VALUE: set a variable of the world's graph (a state or action name; next_<state> and "
                "reward too for --query counterfactual); repeatable, e.g. --do pole_angle=0.1.",
        "multiple": True, "parse": "assignment", "metavar": "NAME=VALUE"})
    rows: int | None = field(default=None, metadata={"help": "A seeded sample of this many factual rows "
                                                             "(default: all)."})
    truth: bool = field(default=False, metadata={"help": "Also step the simulator from each restored state "
                                                         "(MuJoCo envs) and report the errors."})
    support: str | None = field(default=None, metadata={
        "help": "A flow world fitted with a graph whose log p(s*, a*) decides the in-support split (default: "
                "WORLD, when it is one).", "path": True})
    seed: int = field(default=0, metadata={"help": "Seed of the row sample and of random / shuffled actions."})
    json: str | None = field(default=None, metadata={"help": "Also write the summary as JSON.",
                                                     "flags": ("--json",), "path": True})
    device: str = field(default="auto", metadata={"help": DEVICE_HELP})
    env: str | None = field(default=None, metadata={
        "help": "The env of a data set that names none (checked against the world's)."})
    env_module: str | None = field(default=None, metadata=ENV_MODULE)


@dataclass
class GridCounterfactualConfig:
    world: str = field(metadata={"help": "A flow world fitted on the grid (`mood fit-mapper --flow`).",
                                 "argument": True, "path": True})
    data: str = field(metadata={"help": "The grid's exhaustive data set (`mood collect --exhaustive`).",
                                "argument": True, "path": True})
    output: str = field(default="grid-counterfactual", metadata={**OUTPUT, "help": "Output folder."})
    label: str = field(default="CNF", metadata={"help": "The world's label in the table and figure."})


#: Subcommand -> its config (what :mod:`mood_cli.cli.app` builds each command from).
@dataclass
class EvalModelConfig:
    data: str = field(metadata={"help": "The worlds' training split.", "path": True})
    other: str = field(metadata={"help": "The other split (out of distribution for the worlds).", "path": True})
    worlds: list[str] = field(default_factory=list, metadata={
        "help": "World checkpoints of `mood fit-mapper` (any kind), as PATH or LABEL=PATH.", "argument": True,
        "metavar": "WORLD"})
    output: str = field(default="eval-model", metadata={
        **OUTPUT, "help": "Output folder for results.md, results.csv and results.png."})
    horizons: tuple[int, ...] = field(default=(1, 5, 10, 25, 50), metadata={
        "help": "Open-loop horizons H, comma-separated.", "parse": "ints"})
    starts: int = field(default=500, metadata={"help": "Start rows K per split and horizon (fewer if fewer exist)."})
    rows: int = field(default=20_000, metadata={"help": "Rows for the one-step MAE (evenly spaced)."})
    seed: int = field(default=0, metadata={"help": "Seed of the start rows."})
    json: str | None = field(default=None, metadata={"help": "Also write the results as JSON to this file.",
                                                     "flags": ("--json",), "path": True})
    device: str = field(default="auto", metadata={"help": DEVICE_HELP})
    step: str = field(default="auto", metadata={"help": STEP_HELP})
    diverged: float = field(default=10.0, metadata={
        "help": "A start counts as diverged when its H-step error in some state dimension exceeds this many "
                "standard deviations of that dimension in the training split."})


STAGE_CONFIGS: dict[str, type] = {
    "collect": CollectConfig, "split": SplitConfig, "fit-flow": FitFlowConfig, "fit-mapper": FitMapperConfig,
    "train-policy": TrainPolicyConfig, "evaluate": EvaluateConfig, "report": ReportConfig,
    "grid-errors": GridErrorsConfig, "counterfactual": CounterfactualConfig,
    "grid-counterfactual": GridCounterfactualConfig, "eval-model": EvalModelConfig,
}
