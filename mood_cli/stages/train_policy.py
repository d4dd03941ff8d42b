"""``mood train-policy``: train a policy inside a world model (offline) or in the real env (Online).

Every ``eval_every`` episodes the policy is run in the real env, for evaluation only,
and a row goes to ``metrics.csv``: episodes, model return (mean over the training
episodes since the last row), episode length, OOD-truncation rate, real return and
its standard error. The policy checkpoint holds everything the policy needs to act.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import torch

from ..agents import TrainLoop, make_agent
from ..artifacts import check_output_path, load_checkpoint, provenance, save_checkpoint
from ..environments import RealEnv, env_spec
from ..errors import MoodError
from ..evaluation import evaluate_policy
from ..fitting import resolve_device
from ..rollouts import EpisodeBatch
from ..runs import RunDir, progress, run_dir_for
from ..world_models import ModelEnv, world_from_checkpoint

__all__ = ["TrainPolicyConfig", "TrainPolicyResult", "run_train_policy", "method_label"]


@dataclass
class TrainPolicyConfig:
    output: str
    world: str | None = None
    env: str | None = None
    algo: str = "reinforce"
    episodes: int = 5000
    seed: int = 0
    lr: float | None = None
    batch_episodes: int = 50
    eval_every: int = 100
    eval_episodes: int = 10
    logp_threshold: float | None = None
    max_steps: int | None = None
    device: str = "cpu"
    quiet: bool = False


@dataclass
class TrainPolicyResult:
    output: Path
    final_real_return: float
    final_real_se: float
    best_real_return: float
    method: str


def method_label(world_blob: dict | None) -> str:
    """The name a run carries in tables: Online, MOOD-CRL, MOOD-RL, ..."""
    if world_blob is None:
        return "Online"
    if world_blob["world_kind"] == "flow":
        return "MOOD-CRL" if world_blob.get("adjacency") is not None else "MOOD-RL"
    return world_blob["world_kind"].upper()


def run_train_policy(cfg: TrainPolicyConfig) -> TrainPolicyResult:
    if (cfg.world is None) == (cfg.env is None):
        raise MoodError("give exactly one of --world WORLD.pt (offline, in the model) or --env ENV (online)")
    if cfg.episodes < 1 or cfg.eval_every < 1 or cfg.eval_episodes < 1 or cfg.batch_episodes < 1:
        raise MoodError("--episodes, --eval-every, --eval-episodes and --batch-episodes must be at least 1")
    out = check_output_path(cfg.output, [p for p in (cfg.world,) if p])
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    blob = load_checkpoint(cfg.world, "world") if cfg.world else None
    if blob is not None:
        world = world_from_checkpoint(blob)
        env_id = blob["facts"]["env_id"]
        threshold = cfg.logp_threshold if cfg.logp_threshold is not None else blob.get("logp_threshold")
        train_env = ModelEnv(world, blob["start_states"], float("-inf") if threshold is None else threshold,
                             cfg.max_steps, device)
    else:
        env_id = cfg.env
        env_spec(env_id)
        threshold = None
        train_env = RealEnv(env_id, cfg.batch_episodes)
    eval_env = RealEnv(env_id, cfg.eval_episodes)
    agent = make_agent(cfg.algo, train_env, {"lr": cfg.lr, "batch_episodes": cfg.batch_episodes})
    agent.policy.to(device)
    method = method_label(blob)
    run = RunDir(run_dir_for(out), {**asdict(cfg), "method": method, "env_id": env_id,
                                    "logp_threshold_used": threshold})
    window: list[EpisodeBatch] = []
    history: list[tuple[int, float, float]] = []

    def evaluate(done: int) -> None:
        policy_cpu = agent.policy.to("cpu")
        ev = evaluate_policy(eval_env, policy_cpu, cfg.eval_episodes, seed=cfg.seed)
        agent.policy.to(device)
        n_ep = sum(b.n for b in window)
        row = {"episodes": done, "real_return": ev.mean, "real_return_se": ev.se}
        if window:
            row.update({
                "model_return": sum(float(b.returns.sum()) for b in window) / n_ep,
                "model_length": sum(float(b.lengths.sum()) for b in window) / n_ep,
                "truncation_rate": sum(float(b.ood.any(0).sum()) for b in window) / n_ep,
                "termination_rate": sum(float(b.terminated.any(0).sum()) for b in window) / n_ep,
            })
        else:
            row.update({"model_return": float("nan"), "model_length": float("nan"),
                        "truncation_rate": float("nan"), "termination_rate": float("nan")})
        run.metric(row)
        history.append((done, ev.mean, ev.se))
        window.clear()
        bar.advance(0, f"real {ev.mean:7.1f} model {row['model_return']:7.1f}")

    next_eval = [cfg.eval_every]

    def on_batch(done: int, batch: EpisodeBatch, stats: dict[str, float]) -> None:
        window.append(batch)
        bar.advance(batch.n)
        if done >= next_eval[0] or done == cfg.episodes:
            evaluate(done)
            while next_eval[0] <= done:
                next_eval[0] += cfg.eval_every

    with progress(f"train-policy {method} {cfg.algo}", cfg.episodes, cfg.quiet) as bar:
        evaluate(0)
        TrainLoop(train_env, agent, cfg.episodes, cfg.seed, device).run(on_batch)
    eval_env.close()
    policy = agent.policy.to("cpu")
    final = history[-1]
    ckpt = {**policy.to_checkpoint(), "env_id": env_id, "algo": cfg.algo, "method": method,
            "final_eval": {"episodes": final[0], "mean": final[1], "se": final[2]},
            "provenance": provenance("train-policy", asdict(cfg), {"world": cfg.world} if cfg.world else {})}
    save_checkpoint(out, "policy", ckpt)
    res = TrainPolicyResult(out, final[1], final[2], max(h[1] for h in history), method)
    run.finish({**asdict(res), "output": str(out)})
    return res
