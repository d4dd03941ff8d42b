"""Shared helpers for the benchmarks: timing, small real worlds, and the machine description."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
GRAPHS = {"InvertedPendulum-v5": "inverted_pendulum.yaml", "Hopper-v5": "hopper.yaml",
          "Walker2d-v5": "walker.yaml", "HalfCheetah-v5": "halfcheetah.yaml"}


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} cores, torch {torch.__version__}, {torch.get_num_threads()} threads"


def calls_for(fn: Callable[[], object], seconds: float) -> int:
    """The fewest of 1, 2, 5, 10, 20, ... calls of ``fn`` that take at least ``seconds`` (as
    :meth:`timeit.Timer.autorange`): a timing of a few 0.1 ms calls is a window too short for this VM's
    scheduler and clock drift to average out."""
    for i in range(60):
        n = (1, 2, 5)[i % 3] * 10 ** (i // 3)
        if seconds_per_call(fn, n) * n >= seconds:
            return n
    raise RuntimeError("a call that takes no time")


def seconds_per_call(fn: Callable[[], object], number: int) -> float:
    """Wall seconds per call of ``number`` calls of ``fn`` in a row."""
    t = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t) / number


def best_of(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """Median seconds per call over ``repeat`` timings of ``number`` calls (after one warm-up)."""
    fn()
    return statistics.median(seconds_per_call(fn, number) for _ in range(repeat))


def build_worlds(env_id: str, workdir: Path, kinds=("MOOD-CRL", "MOOD-RL", "MLP", "MOPO")) -> dict:
    """Paper-sized world models of each kind, fitted for one epoch on a small real data set
    (speed does not depend on how well a model is trained)."""
    from mood_cli.core.artifacts import load_checkpoint
    from mood_cli.models.worlds import world_from_checkpoint
    from mood_cli.stages.collect import CollectConfig, run_collect
    from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow
    from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper

    workdir.mkdir(parents=True, exist_ok=True)
    data = workdir / "data.h5"
    if not data.exists():
        run_collect(CollectConfig(env=env_id, episodes=20, output=str(data), quiet=True))
    worlds = {}
    for kind in kinds:
        out = workdir / f"{kind}.pt"
        if not out.exists():
            if kind.startswith("MOOD"):
                graph = str(ROOT / "graphs" / GRAPHS[env_id]) if kind == "MOOD-CRL" else None
                run_fit_flow(FitFlowConfig(str(data), str(workdir / f"{kind}_flow.pt"), graph, epochs=1, quiet=True))
                run_fit_mapper(FitMapperConfig(str(data), str(out), str(workdir / f"{kind}_flow.pt"), epochs=1,
                                               quiet=True))
            else:
                run_fit_mapper(FitMapperConfig(str(data), str(out), kind=kind.lower(), epochs=1, quiet=True))
        blob = load_checkpoint(out, "world")
        worlds[kind] = (world_from_checkpoint(blob).eval(), blob["start_states"])
    return worlds
