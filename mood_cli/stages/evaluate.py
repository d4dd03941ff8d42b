"""``mood evaluate``: run a policy checkpoint (or a uniform random policy) in the real env."""

from __future__ import annotations

import json
from dataclasses import dataclass

import torch

from mood_cli.agents.evaluation import EvalResult, d4rl_score, evaluate_policy
from mood_cli.agents.policy import GaussianPolicy, UniformPolicy
from mood_cli.core.artifacts import atomic_write, load_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.envs.real import RealEnv, env_facts, resolve_env
from mood_cli.stages.configs import EvaluateConfig

__all__ = ["EvaluateConfig", "EvaluateResult", "run_evaluate"]


@dataclass
class EvaluateResult:
    env_id: str
    eval: EvalResult
    #: D4RL-normalised (score, standard error), where the env has D4RL reference returns
    d4rl: tuple[float, float] | None


def run_evaluate(cfg: EvaluateConfig) -> EvaluateResult:
    """Evaluate in the real env; writes ``--json`` atomically if asked."""
    if cfg.episodes < 1:
        raise MoodError(f"--episodes must be at least 1, got {cfg.episodes}")
    if cfg.random == (cfg.policy is not None):
        raise MoodError("give a POLICY checkpoint or --random (with --env), not both or neither")
    if cfg.random:
        if not cfg.env:
            raise MoodError("--random needs --env ENV")
        env_id = resolve_env(None, cfg.env, cfg.env_module)
        facts = env_facts(env_id)
        policy = UniformPolicy(torch.tensor(facts["action_low"]), torch.tensor(facts["action_high"]), cfg.seed)
    else:
        blob = load_checkpoint(cfg.policy, "policy")
        env_id = resolve_env(None, cfg.env, cfg.env_module) if cfg.env else resolve_env(
            blob["env_id"], None, cfg.env_module, f"the policy {cfg.policy}")
        facts = env_facts(env_id)
        pc = blob["policy_config"]
        if (pc["obs_dim"], pc["act_dim"]) != (facts["obs_dim"], facts["act_dim"]):
            raise MoodError(f"{cfg.policy} acts on {pc['obs_dim']}/{pc['act_dim']} state/action dimensions but "
                            f"{env_id} has {facts['obs_dim']}/{facts['act_dim']}: evaluate it on "
                            f"{blob['env_id']}")
        policy = GaussianPolicy.from_checkpoint(blob)
    env = RealEnv(env_id, cfg.episodes)
    res = evaluate_policy(env, policy, cfg.episodes, cfg.seed, deterministic=not cfg.stochastic)
    env.close()
    score = d4rl_score(env_id, res.mean, res.se)
    if cfg.json:
        extra = {"d4rl_score": score[0], "d4rl_score_se": score[1]} if score else {}
        with atomic_write(cfg.json) as tmp:
            tmp.write_text(json.dumps({"env_id": env_id, "policy": cfg.policy or "random", "seed": cfg.seed,
                                       **res.as_dict(), **extra}, indent=2))
    return EvaluateResult(env_id, res, score)


