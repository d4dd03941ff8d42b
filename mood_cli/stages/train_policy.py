"""``mood train-policy``: train a policy in a world model (offline), in the real env (Online), or
from the data alone (OptiDICE).

Every ``eval_every`` episodes the policy is run in the real env, for evaluation only,
and a row goes to ``metrics.csv``: episodes, real return and its standard error, and,
for the rollout algorithms, the mean model return, episode length, OOD-truncation rate and
termination rate over the training episodes since the last row; in a flow world, the cut steps
per episode whose factor fell below its own 1% quantile (``cut_state``: log p(s); ``cut_action``:
log p(a | s); ``cut_transition``: log p(s', r | s, a); a cut can count under several). For OptiDICE one
"episode" is ``steps_per_episode`` gradient steps (default 10), so its curve shares the
x-axis. The policy checkpoint holds everything the policy needs to act.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch

from mood_cli.agents import ALGOS, TrainLoop, make_agent
from mood_cli.agents.evaluation import evaluate_policy
from mood_cli.agents.optidice import OptiDICE, OptiDICEConfig
from mood_cli.agents.policy import GaussianPolicy
from mood_cli.core.artifacts import check_output_path, load_checkpoint, provenance, save_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.core.fitting import resolve_device
from mood_cli.core.resume import clear_resume, load_resume, save_resume
from mood_cli.core.runs import RunDir, progress, run_dir_for
from mood_cli.data.datasets import load_dataset
from mood_cli.envs.real import RealEnv, env_facts
from mood_cli.envs.rollouts import EpisodeBatch
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.models.worlds.flow import FACTORS
from mood_cli.models.worlds.model_env import OOD_CUTS, OOD_SCORES, ModelEnv

__all__ = ["TrainPolicyConfig", "TrainPolicyResult", "run_train_policy", "method_label", "ALL_ALGOS"]

ALL_ALGOS = (*ALGOS, "optidice")


@dataclass
class TrainPolicyConfig:
    output: str
    world: str | None = None
    env: str | None = None
    data: str | None = None
    algo: str = "reinforce"
    episodes: int = 5000
    seed: int = 0
    lr: float | None = None
    batch_episodes: int | None = None
    eval_every: int = 100
    eval_episodes: int = 10
    logp_threshold: float | None = None
    max_steps: int | None = None
    alpha: float | None = None
    device: str = "cpu"
    quiet: bool = False
    resume: bool = False
    setting: str | None = None
    ood_cut: str | None = field(default=None, metadata={
        "help": "In a model, a step with log p < c: terminal (default, the paper: the episode ends there, no "
                "reward for the rejected step, no bootstrap) or bootstrap (the step keeps its reward and the "
                "episode is truncated, PPO bootstrapping from the rejected state)."})
    ood_score: str | None = field(default=None, metadata={
        "help": "The score compared with c: tuple (default, the paper: log p(s, a, s', r)) or transition "
                "(log p(s', r | s, a)); c is the world's threshold for that score unless --logp-threshold."})


@dataclass
class TrainPolicyResult:
    output: Path
    final_real_return: float
    final_real_se: float
    best_real_return: float
    method: str


def method_label(world_blob: dict | None, algo: str) -> str:
    """The name a run carries in tables: Online, MOOD-CRL, MOOD-RL, MLP, MOPO, OptiDICE."""
    if algo == "optidice":
        return "OptiDICE"
    if world_blob is None:
        return "Online"
    if world_blob["world_kind"] == "flow":
        return "MOOD-CRL" if world_blob.get("graph") is not None else "MOOD-RL"
    return world_blob["world_kind"].upper()


def _check(cfg: TrainPolicyConfig) -> None:
    if cfg.algo not in ALL_ALGOS:
        raise MoodError(f"unknown --algo '{cfg.algo}': choose one of {', '.join(ALL_ALGOS)}")
    if cfg.algo == "optidice":
        if cfg.data is None or cfg.world or cfg.env:
            raise MoodError("--algo optidice learns from the data alone: give --data DATA.h5 and no --world/--env")
    elif (cfg.world is None) == (cfg.env is None) or cfg.data:
        raise MoodError("give exactly one of --world WORLD.pt (offline, in the model) or --env ENV (online); "
                        "--data is for --algo optidice")
    if (cfg.ood_cut is not None or cfg.ood_score is not None) and cfg.world is None:
        raise MoodError("--ood-cut and --ood-score apply to training in a world model (--world): drop them for "
                        "Online and OptiDICE")
    if cfg.ood_cut is not None and cfg.ood_cut not in OOD_CUTS:
        raise MoodError(f"unknown --ood-cut '{cfg.ood_cut}': choose one of {', '.join(OOD_CUTS)}")
    if cfg.ood_score is not None and cfg.ood_score not in OOD_SCORES:
        raise MoodError(f"unknown --ood-score '{cfg.ood_score}': choose one of {', '.join(OOD_SCORES)}")
    if cfg.episodes < 1 or cfg.eval_every < 1 or cfg.eval_episodes < 1 or (cfg.batch_episodes or 1) < 1:
        raise MoodError("--episodes, --eval-every, --eval-episodes and --batch-episodes must be at least 1")


class Evaluator:
    """Real-env evaluation every ``eval_every`` episodes, written as one metrics row each."""

    def __init__(self, cfg: TrainPolicyConfig, env_id: str, run: RunDir, policy: GaussianPolicy,
                 device: torch.device, model_env: ModelEnv | None = None) -> None:
        self.cfg, self.run, self.policy, self.device = cfg, run, policy, device
        self.model_env = model_env
        self.env = RealEnv(env_id, cfg.eval_episodes)
        self.window: list[EpisodeBatch] = []
        self.history: list[tuple[int, float, float]] = []
        self.next_eval = cfg.eval_every

    def due(self, done: int) -> bool:
        return done >= self.next_eval or done == self.cfg.episodes

    def __call__(self, done: int, extra: dict[str, float] | None = None) -> str:
        ev = evaluate_policy(self.env, self.policy.to("cpu"), self.cfg.eval_episodes, seed=self.cfg.seed)
        self.policy.to(self.device)
        row: dict[str, Any] = {"episodes": done, "real_return": ev.mean, "real_return_se": ev.se}
        w, n_ep = self.window, sum(b.n for b in self.window)
        if self.cfg.algo != "optidice":
            nan = float("nan")
            row.update({
                "model_return": sum(float(b.returns.sum()) for b in w) / n_ep if n_ep else nan,
                "model_length": sum(float(b.lengths.sum()) for b in w) / n_ep if n_ep else nan,
                "truncation_rate": sum(float(b.ood.any(0).sum()) for b in w) / n_ep if n_ep else nan,
                "termination_rate": sum(float((b.terminated & ~b.ood).any(0).sum()) for b in w) / n_ep
                if n_ep else nan,
            })
            env = self.model_env
            if env is not None and env.factor_thresholds is not None:
                row.update({f"cut_{f}": env.cut_counts[f] / n_ep if n_ep else nan for f in FACTORS})
                env.cut_counts = dict.fromkeys(env.cut_counts, 0)
        row.update(extra or {})
        self.run.metric(row)
        self.history.append((done, ev.mean, ev.se))
        self.window.clear()
        while self.next_eval <= done:
            self.next_eval += self.cfg.eval_every
        return f"real {ev.mean:7.1f}" + (f" model {row['model_return']:7.1f}" if "model_return" in row else "")


def run_train_policy(cfg: TrainPolicyConfig) -> TrainPolicyResult:
    _check(cfg)
    out = check_output_path(cfg.output, [p for p in (cfg.world, cfg.data) if p])
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    blob = load_checkpoint(cfg.world, "world") if cfg.world else None
    overrides = {"lr": cfg.lr, "batch_episodes": cfg.batch_episodes, "alpha": cfg.alpha}
    threshold = None
    model_env = None
    if cfg.algo == "optidice":
        data = load_dataset(cfg.data)
        if not data.env_id:
            raise MoodError(f"{cfg.data} names no env id, so the policy cannot be evaluated: re-collect it")
        env_id = data.env_id
        facts = env_facts(env_id)
        policy = GaussianPolicy(facts["obs_dim"], facts["act_dim"], facts["action_low"], facts["action_high"])
        ocfg = OptiDICEConfig(**{k: v for k, v in overrides.items() if v is not None})
        agent: Any = OptiDICE(policy.to(device), data, ocfg, device)
        train_env = None
    else:
        if blob is not None:
            world = world_from_checkpoint(blob)
            env_id = blob["facts"]["env_id"]
            score = cfg.ood_score or "tuple"
            thresholds = blob.get("logp_thresholds") or {"tuple": blob.get("logp_threshold")}
            if cfg.ood_score is not None and (blob["world_kind"] != "flow" or score not in thresholds):
                raise MoodError(f"--ood-score {score} needs a flow world whose density separates into factors "
                                f"(a masked flow with the pass-through mapper, fitted by this mood); {cfg.world} "
                                "has none: drop --ood-score or refit the world")
            threshold = cfg.logp_threshold if cfg.logp_threshold is not None else thresholds.get(score)
            c = float("-inf") if threshold is None else threshold
            model_env = ModelEnv(world, blob["start_states"], c, cfg.max_steps, device, cut=cfg.ood_cut or "terminal",
                                 score=score, factor_thresholds=blob.get("factor_thresholds"))
            train_env: Any = model_env
        else:
            env_id = cfg.env
            train_env = RealEnv(env_id, 1)
        agent = make_agent(cfg.algo, train_env, overrides)
        agent.policy.to(device)
    method = method_label(blob, cfg.algo)
    run_path = run_dir_for(out)
    state = load_resume(run_path, asdict(cfg)) if cfg.resume else None
    run = RunDir(run_path, {**asdict(cfg), "method": method, "env_id": env_id, "logp_threshold_used": threshold,
                            "algo_config": asdict(agent.config)}, resume_rows=state["rows"] if state else None)
    evaluate = Evaluator(cfg, env_id, run, agent.policy, device, model_env)
    gen = torch.Generator().manual_seed(cfg.seed)  # OptiDICE's minibatch sampler
    start = 0
    if state is not None:
        agent.load_state_dict(state["agent"])
        evaluate.history = [tuple(h) for h in state["history"]]
        evaluate.next_eval = int(state["next_eval"])
        gen.set_state(state["gen"])
        torch.set_rng_state(state["rng"])
        start = int(state["done"])
        run.log(f"resumed after {start} episodes")

    def checkpoint(done: int, info: str) -> str:
        """After every evaluation: everything needed to continue exactly from here."""
        if done < cfg.episodes:
            save_resume(run.path, asdict(cfg), {
                "agent": agent.state_dict(), "rng": torch.get_rng_state(), "gen": gen.get_state(), "done": done,
                "history": [list(h) for h in evaluate.history], "next_eval": evaluate.next_eval, "rows": run.rows})
        return info

    with progress(f"train-policy {method} {cfg.algo}", cfg.episodes, cfg.quiet, start) as bar:
        if state is None:
            bar.advance(0, evaluate(0, dict.fromkeys(getattr(agent, "stat_keys", ()), float("nan"))))
        if train_env is None:
            done = start
            while done < cfg.episodes:
                n = min(agent.config.batch_episodes, cfg.episodes - done)
                stats = agent.train(n * agent.config.steps_per_episode, gen)
                done += n
                bar.advance(n, checkpoint(done, evaluate(done, stats)) if evaluate.due(done) else None)
        else:
            def on_batch(done: int, batch: EpisodeBatch, stats: dict[str, float]) -> None:
                evaluate.window.append(batch)
                bar.advance(batch.n, checkpoint(done, evaluate(done)) if evaluate.due(done) else None)

            TrainLoop(train_env, agent, cfg.episodes, cfg.seed, device).run(on_batch, start=start)
    evaluate.env.close()
    policy = agent.policy.to("cpu")
    final = evaluate.history[-1]
    ckpt = {**policy.to_checkpoint(), "env_id": env_id, "algo": cfg.algo, "method": method,
            "final_eval": {"episodes": final[0], "mean": final[1], "se": final[2]},
            "provenance": provenance("train-policy", asdict(cfg),
                                     {k: v for k, v in (("world", cfg.world), ("data", cfg.data)) if v})}
    save_checkpoint(out, "policy", ckpt)
    clear_resume(run.path)
    res = TrainPolicyResult(out, final[1], final[2], max(h[1] for h in evaluate.history), method)
    run.finish({**asdict(res), "output": str(out)})
    return res
