"""Shared fixtures: a small real InvertedPendulum-v5 data set, collected once per session."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
IP_GRAPH = ROOT / "graphs" / "inverted_pendulum.yaml"

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def ip_data(tmp_path_factory) -> Path:
    """120 episodes of the real collector on InvertedPendulum-v5 (about a thousand transitions)."""
    from mood_cli.stages.collect import CollectConfig, run_collect

    out = tmp_path_factory.mktemp("data") / "ip.h5"
    run_collect(CollectConfig(env="InvertedPendulum-v5", episodes=120, output=str(out), seed=0, quiet=True))
    return out


@pytest.fixture(scope="session")
def ip_world(tmp_path_factory, ip_data) -> Path:
    """A causal-flow world fitted for a few epochs on :func:`ip_data`."""
    from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow
    from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper

    d = tmp_path_factory.mktemp("world")
    run_fit_flow(FitFlowConfig(str(ip_data), str(d / "flow.pt"), str(IP_GRAPH), epochs=2, hidden=(16, 16),
                               quiet=True))
    run_fit_mapper(FitMapperConfig(str(ip_data), output=str(d / "world.pt"), flow=str(d / "flow.pt"), epochs=2,
                                   hidden=(32, 32), quiet=True))
    return d / "world.pt"
