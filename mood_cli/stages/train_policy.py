"""``mood train-policy``: train a policy in a world model (offline), in the real env (Online), or
from the data alone (OptiDICE, IQL, TD3+BC, CQL).

Every ``eval_every`` episodes the policy is run in the real env, for evaluation only,
and a row goes to ``metrics.csv``: episodes, real return and its standard error, and,
for the rollout algorithms, the mean model return, episode length, OOD-truncation rate and
termination rate over the training episodes since the last row, the cut steps per episode whose prediction
was unusable (``cut_unusable``: outside the world's support box, non-finite or exploded); in a flow world, the
cut steps per episode whose factor fell below its own 1% quantile (``cut_state``: log p(s); ``cut_action``:
log p(a | s); ``cut_transition``: log p(s', r | s, a); a cut can count under several). For the agents that
learn from the data alone (:data:`~mood_cli.agents.configs.OFFLINE_ALGOS`) one "episode" is
``steps_per_episode`` gradient steps (default 10), so their curves share the x-axis; ``--steps N`` gives
their budget in gradient steps instead (``N / steps_per_episode`` episodes), and ``--eval-every`` counts
episodes for every algorithm. Each row also holds the agent's statistics (``agent.stat_keys``: PPO's losses,
entropy, approximate KL, clip fraction and explained variance; REINFORCE's loss and baseline; OptiDICE's
losses and weights; IQL's, TD3+BC's and CQL's losses and critic values), averaged over the updates since
the last row. The policy checkpoint holds
everything the policy needs to act. ``result.json`` holds the run's final score, ``final_return`` (the mean
of its last 3 evaluations, :func:`~mood_cli.core.stats.final_score`), beside ``last_return`` (the last one).
``--seeds`` (:mod:`mood_cli.stages.train_seeds`) trains several
seeds in one process from the same pieces (:func:`setup_run`, :class:`Training`, :func:`finish_run`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import torch

from mood_cli.agents.base import Agent, OfflineAgent
from mood_cli.agents.configs import ALGO_CONFIGS, OFFLINE_ALGOS
from mood_cli.agents.cql import CQL
from mood_cli.agents.evaluation import evaluate_policy
from mood_cli.agents.iql import IQL
from mood_cli.agents.optidice import OptiDICE, OptiDICEConfig
from mood_cli.agents.policy import GaussianPolicy
from mood_cli.agents.td3bc import TD3BC
from mood_cli.agents.training import ALGOS, TrainLoop, make_agent
from mood_cli.core.artifacts import check_output_path, load_checkpoint, provenance, save_checkpoint
from mood_cli.core.config import check_applicable, overrides
from mood_cli.core.errors import MoodError
from mood_cli.core.fitting import resolve_device
from mood_cli.core.stage import StageRun
from mood_cli.core.stats import WindowMeans, final_score
from mood_cli.data.datasets import load_dataset
from mood_cli.envs.real import RealEnv, env_facts, resolve_env
from mood_cli.envs.rollouts import BatchEnv, EpisodeBatch
from mood_cli.models.fused import NO_NUMBA, fused_available
from mood_cli.models.steps import STEP_KINDS
from mood_cli.models.worlds import WorldModel, world_from_checkpoint
from mood_cli.models.worlds.flow import FACTORS
from mood_cli.models.worlds.model_env import OOD_CUTS, OOD_SCORES, ModelEnv
from mood_cli.paper import OFFLINE_LABELS
from mood_cli.stages.configs import TrainPolicyConfig

__all__ = ["TrainPolicyConfig", "TrainPolicyResult", "run_train_policy", "method_label", "ALL_ALGOS", "setup_run",
           "finish_run", "Training", "check_train_policy", "step_kind", "resolve_budget"]

ALL_ALGOS = (*ALGOS, *OFFLINE_ALGOS)
#: The offline actor-critic agents, each built from the data set, the action bounds and its config.
ACTOR_CRITICS: dict[str, type[IQL] | type[TD3BC] | type[CQL]] = {"iql": IQL, "td3bc": TD3BC, "cql": CQL}


@dataclass
class TrainPolicyResult:
    output: Path
    final_real_return: float
    final_real_se: float
    best_real_return: float
    method: str
    final_return: float  # the mean of the last 3 evaluations (the final score reports use)
    last_return: float  # the last evaluation alone (= final_real_return)
    world_step: str | None = None  # in a world model: the step kind that ran and why (mood_cli.models.steps)


def method_label(world_blob: dict | None, algo: str) -> str:
    """The name a run carries in tables: Online, MOOD-CRL, MOOD-RL, MLP, MOPO, OptiDICE, IQL, TD3+BC, CQL."""
    if algo in OFFLINE_LABELS:
        return OFFLINE_LABELS[algo]
    if world_blob is None:
        return "Online"
    if world_blob["world_kind"] == "flow":
        return "MOOD-CRL" if world_blob.get("graph") is not None else "MOOD-RL"
    return world_blob["world_kind"].upper()


def step_kind(cfg: TrainPolicyConfig) -> str:
    """``--step``, or what the deprecated ``--compile`` / ``--fused`` stand for (one clear MoodError if they
    contradict it)."""
    aliases = [kind for kind, on in (("compiled", cfg.compile), ("fused", cfg.fused)) if on]
    if len(aliases) > 1 or (aliases and cfg.step not in ("auto", aliases[0])):
        raise MoodError(f"--compile and --fused (deprecated) contradict --step {cfg.step}: give --step alone")
    return aliases[0] if aliases else cfg.step


def check_train_policy(cfg: TrainPolicyConfig) -> None:
    """Refuse a bad combination of options (one clear MoodError)."""
    if cfg.algo not in ALL_ALGOS:
        raise MoodError(f"unknown --algo '{cfg.algo}': choose one of {', '.join(ALL_ALGOS)}")
    if cfg.algo in OFFLINE_ALGOS:
        if cfg.data is None or cfg.world:
            raise MoodError(f"--algo {cfg.algo} learns from the data alone: give --data DATA.h5 (and --env only "
                            "where the data names no env) and no --world")
    elif (cfg.world is None) == (cfg.env is None) or cfg.data:
        raise MoodError("give exactly one of --world WORLD.pt (offline, in the model) or --env ENV (online); "
                        f"--data is for --algo {', '.join(OFFLINE_ALGOS)}")
    alias = {True: "bootstrap", False: "terminal", None: cfg.ood_cut}[cfg.ood_bootstrap]
    if cfg.ood_cut is not None and cfg.ood_cut != alias:
        raise MoodError(f"--ood-{alias} (deprecated) contradicts --ood-cut {cfg.ood_cut}: give --ood-cut alone")
    check_applicable(cfg)
    step = step_kind(cfg)
    if step not in STEP_KINDS:
        raise MoodError(f"unknown --step '{step}': choose one of {', '.join(STEP_KINDS)}")
    if cfg.world is None and (cfg.logp_threshold is not None or cfg.max_steps is not None or step != "auto"):
        raise MoodError("--logp-threshold, --max-steps and --step apply to training in a --world model: "
                        "drop them for Online and --data runs")
    if step == "fused" and not fused_available():
        raise MoodError(NO_NUMBA)
    if cfg.world is None and (alias is not None or cfg.ood_score is not None):
        raise MoodError("--ood-cut, --ood-score and --ood-bootstrap/--ood-terminal apply to training in a world "
                        "model (--world): drop them for Online and --data runs")
    if cfg.ood_cut is not None and cfg.ood_cut not in OOD_CUTS:
        raise MoodError(f"unknown --ood-cut '{cfg.ood_cut}': choose one of {', '.join(OOD_CUTS)}")
    if cfg.ood_score is not None and cfg.ood_score not in OOD_SCORES:
        raise MoodError(f"unknown --ood-score '{cfg.ood_score}': choose one of {', '.join(OOD_SCORES)}")
    if cfg.episodes < 1 or cfg.eval_every < 1 or cfg.eval_episodes < 1 or (cfg.batch_episodes or 1) < 1:
        raise MoodError("--episodes, --eval-every, --eval-episodes and --batch-episodes must be at least 1")
    resolve_budget(cfg)


def resolve_budget(cfg: TrainPolicyConfig) -> TrainPolicyConfig:
    """``cfg`` with ``--steps N`` turned into its episodes, ``N / steps_per_episode`` (``cfg`` itself without)."""
    if cfg.steps is None:
        return cfg
    per = cfg.steps_per_episode or next(f.default for f in fields(ALGO_CONFIGS[cfg.algo])
                                        if f.name == "steps_per_episode")
    if cfg.steps < per or cfg.steps % per:
        raise MoodError(f"--steps {cfg.steps} must be a positive multiple of --steps-per-episode {per} (the "
                        "gradient steps of one episode of the x-axis)")
    return replace(cfg, episodes=cfg.steps // per)


class Evaluator:
    """Real-env evaluation every ``eval_every`` episodes, written as one metrics row each.

    The row holds the real return, the model episodes' means since the last row (``window``) and the
    agent's statistics averaged over the updates since the last row (``stats``).
    """

    def __init__(self, cfg: TrainPolicyConfig, env_id: str, run: StageRun, agent: Agent,
                 device: torch.device, model_env: ModelEnv | None = None) -> None:
        self.cfg, self.run, self.policy, self.device = cfg, run, agent.policy, device
        self.model_env = model_env
        self.env = RealEnv(env_id, cfg.eval_episodes)
        self.window: list[EpisodeBatch] = []
        self.stats = WindowMeans(agent.stat_keys)
        self.history: list[tuple[int, float, float]] = []
        self.next_eval = cfg.eval_every

    def due(self, done: int) -> bool:
        return done >= self.next_eval or done == self.cfg.episodes

    def __call__(self, done: int) -> str:
        ev = evaluate_policy(self.env, self.policy.to("cpu"), self.cfg.eval_episodes, seed=self.cfg.seed)
        self.policy.to(self.device)
        row: dict[str, Any] = {"episodes": done, "real_return": ev.mean, "real_return_se": ev.se}
        if self.cfg.algo not in OFFLINE_ALGOS:
            row.update(self._model_means())
        row.update(self.stats.pop())
        self.run.metric(row, step="episodes")
        self.history.append((done, ev.mean, ev.se))
        self.window.clear()
        while self.next_eval <= done:
            self.next_eval += self.cfg.eval_every
        return f"real {ev.mean:7.1f}" + (f" model {row['model_return']:7.1f}" if "model_return" in row else "")

    def _model_means(self) -> dict[str, float]:
        """Mean return, length, OOD-truncation and termination rate of the training episodes in ``window``."""
        w, n_ep = self.window, sum(b.n for b in self.window)
        nan = float("nan")
        means = {
            "model_return": sum(float(b.returns.sum()) for b in w) / n_ep if n_ep else nan,
            "model_length": sum(float(b.lengths.sum()) for b in w) / n_ep if n_ep else nan,
            "truncation_rate": sum(float(b.ood.any(0).sum()) for b in w) / n_ep if n_ep else nan,
            "termination_rate": sum(float((b.terminated & ~b.ood).any(0).sum()) for b in w) / n_ep
            if n_ep else nan,
        }
        env = self.model_env
        if env is not None:  # the cuts of unusable predictions and, in a flow world, the cuts by factor; reset
            counts = env.cut_counts
            keys = ("unusable", *(FACTORS if env.factor_thresholds is not None else ()))
            means.update({f"cut_{k}": counts[k] / n_ep if n_ep else nan for k in keys})
            env.reset_counts()
        return means


def _offline(cfg: TrainPolicyConfig, device: torch.device) -> tuple[OfflineAgent, str]:
    """An agent that learns from the data set alone (``cfg.algo`` in OFFLINE_ALGOS), with a fresh policy for the
    data's env; an actor-critic's actor learning-rate schedule spans the run's ``episodes`` x ``steps_per_episode``
    gradient steps."""
    data = load_dataset(cfg.data)
    env_id = resolve_env(data.env_id, cfg.env, cfg.env_module, cfg.data)
    facts = env_facts(env_id)
    if cfg.algo == "optidice":
        policy = GaussianPolicy(facts["obs_dim"], facts["act_dim"], facts["action_low"], facts["action_high"])
        return OptiDICE(policy.to(device), data, OptiDICEConfig(**overrides(cfg)), device), env_id
    config = ALGO_CONFIGS[cfg.algo](**overrides(cfg))
    agent = ACTOR_CRITICS[cfg.algo](data, facts["action_low"], facts["action_high"], config, device,
                                    cfg.episodes * config.steps_per_episode)
    return agent, env_id


def _train_env(cfg: TrainPolicyConfig, blob: dict | None, device: torch.device,
               world: WorldModel | None = None) -> tuple[BatchEnv, str, float | None]:
    """The env a rollout algorithm trains in (a world model as a ModelEnv, or the real env), its env id and
    the log-likelihood threshold c used. With ``world``, the ModelEnv steps that (shared) world; the world
    is rebuilt all the same, so that the global generator has drawn what a run of its own draws there."""
    if blob is None:
        env_id = resolve_env(None, cfg.env, cfg.env_module)
        return RealEnv(env_id, 1), env_id, None
    score = cfg.ood_score or "tuple"
    thresholds = blob.get("logp_thresholds") or {"tuple": blob.get("logp_threshold")}
    if score not in thresholds:  # a world without a density has no threshold at all: no cut by log p
        raise MoodError(f"--ood-score {score} needs a flow world whose density separates into factors "
                        f"(a masked flow with the pass-through mapper, fitted by this mood); {cfg.world} "
                        "has none: drop --ood-score or refit the world")
    threshold = cfg.logp_threshold if cfg.logp_threshold is not None else thresholds.get(score)
    c = float("-inf") if threshold is None else threshold
    cut = cfg.ood_cut or ("bootstrap" if cfg.ood_bootstrap else "terminal")  # --ood-bootstrap: deprecated alias
    env_id = resolve_env(blob["facts"]["env_id"], None, cfg.env_module, f"the world {cfg.world}")
    built = world_from_checkpoint(blob)
    env = ModelEnv(built if world is None else world, blob["start_states"], c, cfg.max_steps, device, cut=cut,
                   score=score, factor_thresholds=blob.get("factor_thresholds"), step=step_kind(cfg))
    return env, env_id, threshold


def run_train_policy(cfg: TrainPolicyConfig) -> TrainPolicyResult:
    """Train one policy, seeded ``cfg.seed`` (``--seeds``: :func:`mood_cli.stages.train_seeds.run_train_seeds`)."""
    check_train_policy(cfg)
    if cfg.seeds is not None:
        raise ValueError("run_train_policy trains cfg.seed alone: train several seeds with run_train_seeds")
    cfg = resolve_budget(cfg)
    out = check_output_path(cfg.output, [p for p in (cfg.world, cfg.data) if p])
    device = resolve_device(cfg.device)
    blob = load_checkpoint(cfg.world, "world") if cfg.world else None
    agent, train_env, run, record = setup_run(cfg, out, blob, device)
    history = _train(cfg, run, agent, train_env, device, record)
    return finish_run(cfg, out, run, agent, record, history)


def setup_run(cfg: TrainPolicyConfig, out: Path, blob: dict | None, device: torch.device,
              world: WorldModel | None = None) -> tuple[Agent, BatchEnv | None, StageRun, dict[str, Any]]:
    """A run's agent, training env (stepping ``world`` where given), run folder (not yet opened: its resume
    state is read) and what config.yaml records beside the config, built from ``torch.manual_seed(cfg.seed)``."""
    torch.manual_seed(cfg.seed)
    train_env: BatchEnv | None = None
    threshold = None
    agent: Agent
    if cfg.algo in OFFLINE_ALGOS:
        agent, env_id = _offline(cfg, device)
    else:
        train_env, env_id, threshold = _train_env(cfg, blob, device, world)
        agent = make_agent(cfg.algo, train_env, overrides(cfg))
        agent.policy.to(device)
    method = method_label(blob, cfg.algo)
    run = StageRun(out, asdict(cfg), cfg.resume, cfg.quiet)
    record = {"method": method, "env_id": env_id, "logp_threshold_used": threshold,
              "algo_config": asdict(agent.config)}
    if isinstance(train_env, ModelEnv):  # the step kind that ran is part of the result's recipe
        record |= {"step_used": train_env.step_choice.kind, "step_reason": train_env.step_choice.reason}
    return agent, train_env, run, record


def finish_run(cfg: TrainPolicyConfig, out: Path, run: StageRun, agent: Agent, record: dict[str, Any],
               history: list[tuple[int, float, float]]) -> TrainPolicyResult:
    """Write the policy checkpoint and result.json of a trained run."""
    env_id, method = record["env_id"], record["method"]
    policy = agent.policy.to("cpu")
    final, score = history[-1], final_score([(h[0], h[1]) for h in history])
    ckpt = {**policy.to_checkpoint(), "env_id": env_id, "algo": cfg.algo, "method": method,
            "final_eval": {"episodes": final[0], "mean": final[1], "se": final[2], "final_return": score},
            "world_step": record.get("step_used"),
            "provenance": provenance("train-policy", {**asdict(cfg), "step_used": record.get("step_used")},
                                     {k: v for k, v in (("world", cfg.world), ("data", cfg.data)) if v})}
    save_checkpoint(out, "policy", ckpt)
    step = f"{record['step_used']} ({record['step_reason']})" if "step_used" in record else None
    res = TrainPolicyResult(out, final[1], final[2], max(h[1] for h in history), method, score, final[1], step)
    run.finish(res)
    return res


class Training:
    """One run's training bookkeeping: its opened run folder, restored state, evaluations (a metrics row and
    a resume checkpoint every ``eval_every`` episodes) and progress bar."""

    def __init__(self, cfg: TrainPolicyConfig, run: StageRun, agent: Agent, train_env: BatchEnv | None,
                 device: torch.device, record: dict[str, Any]) -> None:
        self.cfg, self.run, self.agent, self.record = cfg, run, agent, record
        state = run.state
        self.start = int(state["done"]) if state is not None else 0
        run.open(record, resumed=f"resumed after {self.start} episodes", tensorboard=cfg.tensorboard)
        if "step_used" in record:
            run.log(f"world step: {record['step_used']} ({record['step_reason']})")
        self.evaluate = Evaluator(cfg, record["env_id"], run, agent, device,
                                  train_env if isinstance(train_env, ModelEnv) else None)
        self.gen = torch.Generator().manual_seed(cfg.seed)  # the offline agents' minibatches (and noise)
        if state is not None:
            agent.load_state_dict(state["agent"])
            self.evaluate.history = [tuple(h) for h in state["history"]]
            self.evaluate.next_eval = int(state["next_eval"])
            self.gen.set_state(state["gen"])
            torch.set_rng_state(state["rng"])
        self.bar: Any = None

    @property
    def title(self) -> str:
        return f"train-policy {self.record['method']} {self.cfg.algo}"

    def begin(self, bar: Any) -> None:
        """Show progress on ``bar``; a fresh run evaluates its initial policy first."""
        self.bar = bar
        if self.run.state is None:
            bar.advance(0, self.evaluate(0))

    def checkpoint(self, done: int, info: str) -> str:
        """After every evaluation: everything needed to continue exactly from here."""
        ev = self.evaluate
        if done < self.cfg.episodes:
            self.run.save({"agent": self.agent.state_dict(), "rng": torch.get_rng_state(), "gen": self.gen.get_state(),
                           "done": done, "history": [list(h) for h in ev.history], "next_eval": ev.next_eval})
        return info

    def after_update(self, done: int, n: int, stats: dict[str, float], batch: EpisodeBatch | None = None) -> None:
        self.evaluate.stats.add(stats)
        if batch is not None:
            self.evaluate.window.append(batch)
        self.bar.advance(n, self.checkpoint(done, self.evaluate(done)) if self.evaluate.due(done) else None)

    def on_batch(self, done: int, batch: EpisodeBatch, stats: dict[str, float]) -> None:
        """:class:`~mood_cli.agents.training.TrainLoop`'s callback."""
        self.after_update(done, batch.n, stats, batch)

    def close(self) -> list[tuple[int, float, float]]:
        """Close the evaluation env; the evaluations (episodes, mean, standard error)."""
        self.evaluate.env.close()
        return self.evaluate.history


def _train(cfg: TrainPolicyConfig, run: StageRun, agent: Agent, train_env: BatchEnv | None, device: torch.device,
           record: dict[str, Any]) -> list[tuple[int, float, float]]:
    """Train ``agent`` for ``cfg.episodes`` episodes with an evaluation row (and a resume checkpoint) every
    ``eval_every``; returns the evaluations (episodes, mean, standard error)."""
    t = Training(cfg, run, agent, train_env, device, record)
    with run.progress(t.title, cfg.episodes, t.start) as bar:
        t.begin(bar)
        if isinstance(agent, OfflineAgent):
            done = t.start
            while done < cfg.episodes:
                # chunks end at every evaluation, so that one lands every eval_every episodes exactly
                n = min(agent.config.batch_episodes, cfg.episodes - done, t.evaluate.next_eval - done)
                stats = agent.train(n * agent.config.steps_per_episode, t.gen)
                done += n
                t.after_update(done, n, stats)
        else:
            TrainLoop(train_env, agent, cfg.episodes, cfg.seed, device).run(t.on_batch, start=t.start)
    return t.close()
