"""Real-env evaluation: seeded episodes, mean and standard error of the return."""

from __future__ import annotations

from dataclasses import dataclass

from mood_cli.agents.policy import GaussianPolicy, PolicyActor
from mood_cli.core.stats import mean_se
from mood_cli.envs.real import RealEnv
from mood_cli.envs.rollouts import Policy, rollout, rollout_arrays
from mood_cli.envs.specs import builtin_spec

__all__ = ["EvalResult", "evaluate_policy", "d4rl_score", "EVAL_SEED"]

EVAL_SEED = 10_000_019  # evaluation episodes never share reset seeds with training episodes


@dataclass
class EvalResult:
    mean: float
    se: float
    returns: list[float]
    lengths: list[int]

    def as_dict(self) -> dict:
        return {"mean": self.mean, "se": self.se, "episodes": len(self.returns),
                "returns": self.returns, "lengths": self.lengths}


def d4rl_score(env_id: str, mean: float, se: float = 0.0) -> tuple[float, float] | None:
    """D4RL's normalised score of a mean return and its standard error::

        score = 100 (R - R_random) / (R_expert - R_random),   se_score = 100 se / (R_expert - R_random)

    ``None`` for an env D4RL has no reference returns for (InvertedPendulum, the grid). The
    references are D4RL's for the -v2 envs, by which offline-RL papers normalise v5 returns too.

    >>> d4rl_score("Hopper-v5", 3234.3)
    (100.0, 0.0)
    """
    spec = builtin_spec(env_id)
    ref = spec.d4rl_reference if spec is not None else None
    if ref is None:
        return None
    low, high = ref
    return 100.0 * (mean - low) / (high - low), 100.0 * se / (high - low)


def evaluate_policy(env: RealEnv, policy: Policy, episodes: int, seed: int = 0,
                    deterministic: bool = True) -> EvalResult:
    """Run ``episodes`` seeded episodes in the real env (seeds ``EVAL_SEED + seed*1000 + i``).

    A Gaussian policy on the CPU acts through :class:`PolicyActor` in the numpy loop of
    :func:`~mood_cli.envs.rollouts.rollout_arrays`: the episodes :func:`rollout` plays, bit for bit, at a
    fraction of the per-step torch overhead."""
    was_training = getattr(policy, "training", False)
    if hasattr(policy, "eval"):
        policy.eval()
    first = EVAL_SEED + seed * 1000
    if isinstance(policy, GaussianPolicy) and policy.low.device.type == "cpu":
        batch = rollout_arrays(env, PolicyActor(policy, deterministic=deterministic), episodes, first)
    else:
        batch = rollout(env, policy, episodes, first, deterministic=deterministic)
    if was_training:
        policy.train()
    rets = batch.returns.tolist()
    mean, se = mean_se(rets)
    return EvalResult(mean, se, rets, [int(n) for n in batch.lengths])


