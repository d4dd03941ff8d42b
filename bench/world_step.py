"""World-model steps per second, batched, against the real MuJoCo env's steps per second.

    python bench/world_step.py [--envs Walker2d-v5 ...] [--batches 1 64 256 1024] [--compile] [--fused]

Prints one table per env: steps/s of each model kind at each batch size and the ratio to the
real env stepped with random actions (one env, gymnasium's own wrappers, in the same run: the
mean of a reading just before and one just after the models, since this VM's speed drifts).
With ``--compile`` each kind also gets a row for its step through ``torch.compile``
(:mod:`mood_cli.models.compiled`, rows padded to a power of two; compile time not counted), and
the largest difference from the eager step's next states and log-likelihoods. With ``--fused`` the flow
worlds also get a row for ``train-policy --fused``'s step (:mod:`mood_cli.models.fused`: numba kernels up
to ``FUSED_MAX_ROWS`` rows, the eager step above; compile time not counted), with the same difference.
"""

from __future__ import annotations

import argparse
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import torch
from common import best_of, build_worlds, machine

from mood_cli.envs.real import make_env
from mood_cli.models.compiled import RowCompiled
from mood_cli.models.fused import FUSED_MAX_ROWS, FusedFlowStep

T = TypeVar("T")


def real_steps_per_second(env_id: str, steps: int = 5000) -> float:
    env = make_env(env_id)  # gymnasium.make, with MuJoCo warnings kept out of MUJOCO_LOG.TXT
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]

    def run() -> None:
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    return steps / best_of(run, repeat=3)


def around_real_env(env_id: str, work: Callable[[], T]) -> tuple[float, float, float, T]:
    """Run ``work`` between two readings of the real env's rate: ``(mean, before, after, result)``.

    This VM's speed drifts by up to a third within a minute, and a reading right after minutes of
    matrix products is lower, so a ratio against one reading measures the drift as much as the code.
    """
    before = real_steps_per_second(env_id)
    result = work()
    after = real_steps_per_second(env_id)
    return (before + after) / 2, before, after, result


def batch(world, starts: torch.Tensor, b: int) -> tuple[torch.Tensor, torch.Tensor]:
    """``b`` seeded start states and uniform random actions."""
    s = starts[torch.randint(len(starts), (b,), generator=torch.Generator().manual_seed(0))]
    a = torch.rand(b, world.act_dim, generator=torch.Generator().manual_seed(1)) * 2 - 1
    return s, a


def time_step(world, starts: torch.Tensor, step: Callable, b: int) -> float:
    """Median seconds of one ``step(s, a)`` on a batch of ``b`` (after a warm-up call, which compiles)."""
    s, a = batch(world, starts, b)
    world.generator = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        return best_of(lambda: step(s, a), repeat=5, number=3)


def compiled_step(world) -> Callable:
    """What ``train-policy --compile`` compiles (``ModelEnv``): the prediction from the step's random numbers,
    drawn outside the graph (MOPO's generator cannot be traced), and the termination rule."""

    def predict(s: torch.Tensor, a: torch.Tensor, *drawn: torch.Tensor) -> tuple[torch.Tensor, ...]:
        nxt, r, logp, _ = world.predict_drawn(s, a, drawn)
        return nxt, r, world.terminated(nxt), logp

    compiled = RowCompiled(predict)
    return lambda s, a: compiled(s, a, *world.draw(len(s), world.generator))


def fused_step(world) -> Callable:
    """``world.step`` with the prediction of :class:`FusedFlowStep` up to ``FUSED_MAX_ROWS`` rows."""
    fused = FusedFlowStep(world)
    fused.warm_up()

    def step(s: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, ...]:
        if len(s) > FUSED_MAX_ROWS:
            return world.step(s, a)
        nxt, r, logp, _, _, done = fused.step(s, a)
        return nxt, r, done, logp

    return step


def step_error(world, starts: torch.Tensor, step: Callable, b: int) -> float:
    s, a = batch(world, starts, b)
    with torch.inference_mode():
        world.generator = torch.Generator().manual_seed(0)
        eager = world.step(s, a)
        world.generator = torch.Generator().manual_seed(0)
        comp = step(s, a)
    return max(float((eager[i] - comp[i]).abs().max()) for i in (0, 3) if torch.isfinite(eager[i]).all())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="+", default=["InvertedPendulum-v5", "Hopper-v5", "Walker2d-v5",
                                                    "HalfCheetah-v5"])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 64, 256, 1024])
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--compile", action="store_true", help="also time each world's step through torch.compile")
    ap.add_argument("--fused", action="store_true", help="also time the flow worlds' step through numba kernels")
    args = ap.parse_args()
    print(f"machine: {machine()}")
    work = Path(args.workdir or tempfile.mkdtemp(prefix="mood-bench-"))
    for env_id in args.envs:
        worlds = build_worlds(env_id, work / env_id)

        errors: dict[str, float] = {}

        def time_models(worlds=worlds, errors=errors) -> dict[str, list[float]]:
            rates: dict[str, list[float]] = {}
            for kind, (world, starts) in worlds.items():
                steps = {kind: world.step}
                if args.compile:
                    steps[f"{kind} compiled"] = compiled_step(world)
                if args.fused and kind.startswith("MOOD"):
                    steps[f"{kind} fused"] = fused_step(world)
                for name, step in steps.items():
                    for b in args.batches:
                        rates.setdefault(name, []).append(b / time_step(world, starts, step, b))
                    if name != kind:
                        small = [b for b in args.batches if b <= FUSED_MAX_ROWS] or args.batches
                        errors[name] = max(step_error(world, starts, step, b) for b in (max(small), max(args.batches)))
            return rates

        real, before, after, rates = around_real_env(env_id, time_models)
        print(f"\n{env_id}: real env {real:,.0f} steps/s (random actions, 1 env; {before:,.0f} before the "
              f"models, {after:,.0f} after)")
        print(f"{'model':19s} " + " ".join(f"{'batch ' + str(b):>22s}" for b in args.batches))
        for kind, row in rates.items():
            print(f"{kind:19s} " + " ".join(f"{f'{r:,.0f} ({r / real:5.1f}x)':>22s}" for r in row))
        for kind, err in errors.items():
            print(f"{kind}: largest |difference| from the eager step (s' and log p) {err:.1e}")


if __name__ == "__main__":
    main()
