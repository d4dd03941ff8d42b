"""World-model steps per second, batched, against the real MuJoCo env's steps per second.

    python bench/world_step.py [--envs Walker2d-v5 ...] [--batches 1 10 64 1024] [--kinds MOOD-CRL ...]
        [--steps auto eager fused compiled]

Prints one table per env: steps/s of each model kind at each batch size and its ratio to the real env
stepped with random actions (one env, gymnasium's own wrappers). Each ratio is paired: the model and the
real env are timed in turn, 5 times for at least 0.2 s each, and the ratio is the median of the 5 pairs'
ratios, since this VM's speed drifts by up to a third within a minute.
Each world is stepped as ``train-policy`` steps it (:func:`mood_cli.models.steps.world_predictor`, the
prediction and the step's checks), by default with the default step, ``auto``: what a user gets with no
flags. ``--steps`` times other kinds too (a row each, ``MOOD-CRL eager``, ...; a kind that cannot step a world,
``fused`` for MLP or MOPO, is skipped), with the largest difference of each from the eager step's next states
and log-likelihoods (compile time not counted). ``--without-box`` also times each flow world with its support box
removed (rows ``... no box``): what the box's check costs, in the same run.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import torch
from common import best_of, build_worlds, calls_for, machine, seconds_per_call

from mood_cli.core.errors import MoodError
from mood_cli.envs.real import make_env
from mood_cli.models.fused import FUSED_MAX_ROWS
from mood_cli.models.steps import STEP_KINDS, choose_step, world_predictor

T = TypeVar("T")
ROUNDS = 5  # paired readings of each model and batch


def real_env_step(env_id: str, steps: int = 5000) -> Callable[[], None]:
    """One step of the real env (one env, gymnasium's own wrappers) per call, with ``steps`` seeded random
    actions in turn and a reset at each episode's end."""
    env = make_env(env_id)  # gymnasium.make, with MuJoCo warnings kept out of MUJOCO_LOG.TXT
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(steps)]
    at = itertools.count()

    def step() -> None:
        _, _, term, trunc, _ = env.step(actions[next(at) % steps])
        if term or trunc:
            env.reset()

    return step


def real_steps_per_second(env_id: str, steps: int = 5000) -> float:
    step = real_env_step(env_id, steps)
    return 1 / best_of(step, repeat=3, number=steps)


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
    """``b`` seeded start states and uniform random actions, on the world's device."""
    s = starts[torch.randint(len(starts), (b,), generator=torch.Generator().manual_seed(0))]
    a = torch.rand(b, world.act_dim, generator=torch.Generator().manual_seed(1)) * 2 - 1
    return s.to(world.rule.dims.device), a.to(world.rule.dims.device)


def seeded(world) -> None:
    """Reset a sampling world's generator (MOPO's), on its device."""
    world.generator = torch.Generator(device=world.rule.dims.device).manual_seed(0)


def paired_rates(real: Callable[[], None], step: Callable, world, starts: torch.Tensor, b: int,
                 rounds: int = ROUNDS, seconds: float = 0.2) -> tuple[float, float, float]:
    """Steps/s of ``step(s, a)`` on a batch of ``b`` and of the real env, timed in turn ``rounds`` times
    for at least ``seconds`` each (after a warm-up call, which compiles): ``(model, real, ratio)``, each the
    median over the rounds, the ratio of each round's pair. This VM's speed drifts by up to a third within
    a minute (and drops after minutes of matrix products), so a ratio is only as good as its two readings
    are close in time."""
    s, a = batch(world, starts, b)
    seeded(world)
    cuda = s.is_cuda
    with torch.inference_mode():
        model = (lambda: (step(s, a), torch.cuda.synchronize())) if cuda else (lambda: step(s, a))  # noqa: E731
        model()
        n_model, n_real = calls_for(model, seconds), calls_for(real, seconds)
        pairs = [(b / seconds_per_call(model, n_model), 1 / seconds_per_call(real, n_real)) for _ in range(rounds)]
    return (statistics.median(m for m, _ in pairs), statistics.median(r for _, r in pairs),
            statistics.median(m / r for m, r in pairs))


def world_step(world, kind: str, device: str = "cpu") -> Callable | None:
    """``(s, a) -> (s', r, done, log p)`` of ``world`` as ``train-policy --step kind`` runs it (the prediction
    from the step's random numbers, drawn outside a compiled graph), or None where ``kind`` cannot step it."""
    try:
        choice = choose_step(world, kind, device)
    except MoodError:
        return None
    if choice.fused is not None:
        choice.fused.warm_up()
    predict = world_predictor(world, choice)

    def step(s: torch.Tensor, a: torch.Tensor) -> tuple[torch.Tensor, ...]:
        nxt, r, logp, _, _, done = predict(s, a, *world.draw(len(s), world.generator))
        return nxt, r, done, logp

    step.kind = choice.kind
    return step


def step_error(world, starts: torch.Tensor, step: Callable, b: int) -> float:
    s, a = batch(world, starts, b)
    with torch.inference_mode():
        seeded(world)
        eager = world.step(s, a)
        seeded(world)
        comp = step(s, a)
    return max(float((eager[i] - comp[i]).abs().max()) for i in (0, 3) if torch.isfinite(eager[i]).all())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--envs", nargs="+", default=["InvertedPendulum-v5", "Hopper-v5", "Walker2d-v5",
                                                    "HalfCheetah-v5"])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 10, 64, 1024])
    kinds = ["MOOD-CRL", "MOOD-RL", "MLP", "MOPO"]
    ap.add_argument("--kinds", nargs="+", default=kinds, choices=kinds, help="world kinds to time")
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--steps", nargs="+", default=["auto"], choices=STEP_KINDS,
                    help="step kinds to time (default: auto, the default step of train-policy and mood/World-v0)")
    ap.add_argument("--device", default="cpu", help="where the worlds step: cpu or cuda (the real env is on the CPU)")
    ap.add_argument("--without-box", action="store_true",
                    help="also time each world that has a support box (fit-mapper --state-box) without it")
    args = ap.parse_args()
    print(f"machine: {machine()}; worlds on {args.device}"
          + (f" ({torch.cuda.get_device_name()})" if args.device.startswith("cuda") else ""))
    work = Path(args.workdir or tempfile.mkdtemp(prefix="mood-bench-"))
    for env_id in args.envs:
        worlds = build_worlds(env_id, work / env_id, kinds=args.kinds)

        real = real_env_step(env_id)
        errors: dict[str, float] = {}
        rates: dict[str, list[tuple[float, float, float]]] = {}
        for (kind, (world, starts)), k, boxed in itertools.product(worlds.items(), args.steps, (True, False)):
            world.to(args.device)
            box = world.box
            if not boxed:
                if box is None or not args.without_box:
                    continue
                world.box = None
            step = world_step(world, k, args.device)
            if step is not None:
                name = f"{kind} {k}" + (f" ({step.kind})" if k == "auto" else "") + ("" if boxed else " no box")
                rates[name] = [paired_rates(real, step, world, starts, b) for b in args.batches]
                if step.kind != "eager":
                    small = [b for b in args.batches if b <= FUSED_MAX_ROWS] or args.batches
                    errors[name] = max(step_error(world, starts, step, b) for b in (max(small), max(args.batches)))
            world.box = box
        reals = [r for row in rates.values() for _, r, _ in row]
        print(f"\n{env_id}: real env {statistics.median(reals):,.0f} steps/s (random actions, 1 env; median of "
              f"the readings paired with the models', {min(reals):,.0f}-{max(reals):,.0f}); a ratio is the "
              f"median of its {ROUNDS} pairs")
        print(f"{'model':30s} " + " ".join(f"{'batch ' + str(b):>22s}" for b in args.batches))
        for kind, row in rates.items():
            print(f"{kind:30s} " + " ".join(f"{f'{m:,.0f} ({x:6.2f}x)':>22s}" for m, _, x in row))
        for kind, err in errors.items():
            print(f"{kind}: largest |difference| from the eager step (s' and log p) {err:.1e}")


if __name__ == "__main__":
    main()
