"""``mood train-policy --seeds 0,1,2``: several seeds of one policy run in one process.

Seed ``k``'s run is the one ``--seed k -o FOLDER/seedk.pt`` makes, ``FOLDER`` being ``-o`` without its
suffix (``-o runs/ip/crl.pt --seeds 0,1`` writes ``runs/ip/crl/seed0.pt`` with its run folder
``runs/ip/crl/seed0/``, and ``seed1``): the same config.yaml (seed k, no seeds), metrics.csv, log.txt,
result.json, resume.pt and policy checkpoint, so reports, ``--resume`` and ``mood evaluate`` see k
ordinary runs. ``--resume`` continues each seed from its own resume.pt.

In a world model the seeds train side by side (:func:`~mood_cli.agents.training.train_together`):
each round rolls out every seed's next batch of episodes together, and each world-model step predicts
the alive rows of all seeds in one batched call
(:func:`~mood_cli.models.worlds.model_env.step_together`): a step's cost grows slowly with its rows
while they are few, so three seeds' batches cost much less than three steps. Every seed is set up
as its own run sets itself up (``torch.manual_seed(k)``, then the world, the agent) and keeps its own
policy, optimisers, reset seeds, torch generator state (:class:`~mood_cli.core.rng.RngStream`) and, in a
sampling world (MOPO), its own sampling generator; so its random numbers are exactly those of
``--seed k``, and its results differ from ``--seed k``'s only by the rounding of matrix products
computed at another batch size (``docs/design.md``, "Several seeds in one process"). The same
``--seeds`` command reproduces itself exactly. Online and OptiDICE have no model step to share and
train the seeds one after another, each exactly as ``--seed k``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from mood_cli.agents.base import Agent
from mood_cli.agents.training import TrainLoop, train_together
from mood_cli.core.artifacts import check_output_dir, check_output_path, load_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.core.fitting import resolve_device
from mood_cli.core.rng import RngStream
from mood_cli.core.runs import progress_bars
from mood_cli.core.stage import StageRun
from mood_cli.models.worlds.model_env import ModelEnv, step_together
from mood_cli.stages.train_policy import (
    Training,
    TrainPolicyConfig,
    TrainPolicyResult,
    check_train_policy,
    finish_run,
    run_train_policy,
    setup_run,
)

__all__ = ["run_train_seeds", "seed_output", "seed_configs"]


def seed_output(output: str | Path, seed: int) -> Path:
    """Seed ``seed``'s policy checkpoint under ``--seeds``: ``-o`` without its suffix, then ``seed{seed}.pt``."""
    base = Path(output)
    return (base.with_suffix("") if base.suffix else base) / f"seed{seed}.pt"


def seed_configs(cfg: TrainPolicyConfig) -> list[TrainPolicyConfig]:
    """The single-seed config of each of ``cfg.seeds``."""
    return [replace(cfg, seed=k, seeds=None, output=str(seed_output(cfg.output, k))) for k in cfg.seeds or ()]


def run_train_seeds(cfg: TrainPolicyConfig) -> list[TrainPolicyResult]:
    """Train ``cfg.seeds`` (each as ``--seed k`` would, see the module's text), or ``cfg.seed`` alone."""
    if cfg.seeds is None:
        return [run_train_policy(cfg)]
    if cfg.seed != 0:
        raise MoodError(f"--seed {cfg.seed} and --seeds both given: give one of them")
    configs = seed_configs(cfg)
    check_train_policy(configs[0])
    check_output_dir(seed_output(cfg.output, 0).parent)
    inputs = [p for p in (cfg.world, cfg.data) if p]
    outs = [check_output_path(c.output, inputs) for c in configs]
    if cfg.world is None:  # Online and OptiDICE: nothing to step together
        return [run_train_policy(c) for c in configs]
    return _train_jointly(configs, outs)


@dataclass
class _Seed:
    """One seed's pieces in a joint run."""

    cfg: TrainPolicyConfig
    out: Path
    agent: Agent
    env: ModelEnv
    run: StageRun
    record: dict[str, Any]
    rng: RngStream


def _train_jointly(configs: list[TrainPolicyConfig], outs: list[Path]) -> list[TrainPolicyResult]:
    """The seeds of one world model side by side, stepping one shared world."""
    first = configs[0]
    device = resolve_device(first.device)
    blob = load_checkpoint(first.world, "world")
    seeds: list[_Seed] = []
    for c, out in zip(configs, outs, strict=True):  # every run folder is read before any is written
        agent, env, run, record = setup_run(c, out, blob, device, seeds[0].env.world if seeds else None)
        seeds.append(_Seed(c, out, agent, env, run, record, RngStream(device)))
    trainings = []
    for sd in seeds:
        with sd.rng.active():
            trainings.append(Training(sd.cfg, sd.run, sd.agent, sd.env, device, sd.record))
    pairs = list(zip(seeds, trainings, strict=True))
    with progress_bars([(f"{t.title} seed {sd.cfg.seed}", sd.cfg.episodes, t.start) for sd, t in pairs],
                       first.quiet) as bars:
        for (sd, t), bar in zip(pairs, bars, strict=True):
            with sd.rng.active():
                t.begin(bar)
        train_together([TrainLoop(sd.env, sd.agent, sd.cfg.episodes, sd.cfg.seed, device) for sd in seeds],
                       [t.on_batch for t in trainings], [t.start for t in trainings], [sd.rng for sd in seeds],
                       step_together)
    return [finish_run(sd.cfg, sd.out, sd.run, sd.agent, sd.record, t.close()) for sd, t in pairs]
