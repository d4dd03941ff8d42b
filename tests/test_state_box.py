"""The support box (``fit-mapper --state-box``): a world step whose next state leaves the training split's
widened range is cut as out of distribution, in the eager step, the fused step and eval-model alike."""

from __future__ import annotations

import pytest
import torch

from mood_cli.core.artifacts import load_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import load_dataset
from mood_cli.models.worlds import world_from_checkpoint
from mood_cli.models.worlds.base import StateBox
from mood_cli.models.worlds.model_env import ModelEnv
from mood_cli.stages.fit_mapper import FitMapperConfig, run_fit_mapper


def test_the_box_is_the_data_range_widened_by_the_margin():
    x = torch.tensor([[0.0, -1.0], [2.0, 1.0], [1.0, 0.0]])
    box = StateBox.from_data(x, 0.5)
    assert box.low.tolist() == [-1.0, -2.0] and box.high.tolist() == [3.0, 2.0]
    assert box.inside(torch.tensor([[3.0, 2.0], [3.01, 0.0], [float("nan"), 0.0]])).tolist() == [True, False, False]
    again = StateBox.from_checkpoint(box.to_checkpoint())
    assert torch.equal(again.low, box.low) and again.margin == 0.5


@pytest.fixture(scope="module")
def boxed_world(ip_data, ip_world, tmp_path_factory):
    """The test world's flow with a mapper fitted under a box of margin 0 (the data's exact range)."""
    out = tmp_path_factory.mktemp("boxed") / "world.pt"
    blob = load_checkpoint(ip_world, "world")
    flow = blob["provenance"]["inputs"]["flow"]["path"]
    run_fit_mapper(FitMapperConfig(str(ip_data), output=str(out), flow=flow, epochs=2, hidden=(32, 32),
                                   state_box="0", quiet=True))
    return out


def test_fit_mapper_stores_the_box_and_every_step_cuts_outside_it(boxed_world, ip_data):
    blob = load_checkpoint(boxed_world, "world")
    data = load_dataset(ip_data)
    assert blob["state_box"]["margin"] == 0.0
    assert blob["state_box"]["low"] == pytest.approx(data.next_observations.min(0).tolist())
    world = world_from_checkpoint(blob)
    assert world.box is not None
    starts = blob["start_states"]
    # a step whose prediction leaves the box is cut (terminal cut: the state kept, no reward), fused or eager
    envs = {step: ModelEnv(world, starts, step=step) for step in ("eager", "fused")}
    for env in envs.values():
        env.reset(8, 0)
    a = torch.full((8, 1), 3.0)  # full force: the cart leaves the data's range within a few steps
    idx = torch.arange(8)
    cut_any = False
    for _ in range(30):
        e, f = envs["eager"].step(idx, a), envs["fused"].step(idx, a)
        assert torch.equal(e.ood, f.ood) and torch.equal(e.terminated, f.terminated)
        cut_any |= bool(e.ood.any())
        alive = ~(e.terminated | e.truncated)
        idx, a = idx[alive], a[alive]
        if not len(idx):
            break
    assert cut_any
    assert envs["eager"].cut_counts["cuts"] == envs["fused"].cut_counts["cuts"] > 0
    # no log-p threshold here (c = -inf): every cut is an unusable prediction, and counted as one
    assert all(env.cut_counts["unusable"] == env.cut_counts["cuts"] for env in envs.values())


def test_a_bad_state_box_is_one_error(ip_data, tmp_path):
    for bad in ("-1", "wide", "inf"):
        with pytest.raises(MoodError, match="--state-box"):
            run_fit_mapper(FitMapperConfig(str(ip_data), output=str(tmp_path / "w.pt"), kind="mlp", state_box=bad))
    assert not (tmp_path / "w.pt").exists()


def test_auto_boxes_flow_worlds_only(ip_world, ip_data, tmp_path):
    """``--state-box auto`` (the default) gives a flow world the box of margin 0.1 and the baselines none."""
    from mood_cli.stages.fit_mapper import AUTO_BOX_MARGIN

    assert AUTO_BOX_MARGIN == {"flow": 0.1, "mlp": None, "mopo": None}
    blob = load_checkpoint(ip_world, "world")  # the test world, fitted with the defaults
    assert blob["state_box"]["margin"] == 0.1
    run_fit_mapper(FitMapperConfig(str(ip_data), output=str(tmp_path / "mlp.pt"), kind="mlp", epochs=1,
                                   hidden=(8,), quiet=True))
    assert load_checkpoint(tmp_path / "mlp.pt", "world")["state_box"] is None


def test_counterfactual_answers_do_not_depend_on_the_box(ip_world, ip_data, tmp_path):
    """The box decides where a rollout may go on; a one-step counterfactual query is answered with the same
    weights and the same finite-prediction rule whether or not the world holds one (here a box of the data's
    central half, which many answers leave)."""
    import h5py
    import numpy as np

    from mood_cli.core.artifacts import save_checkpoint
    from mood_cli.stages.counterfactual import CounterfactualConfig, run_counterfactual

    blob = load_checkpoint(ip_world, "world")
    nxt = load_dataset(ip_data).next_observations
    lo, hi = np.quantile(nxt, 0.25, axis=0), np.quantile(nxt, 0.75, axis=0)
    blob["state_box"] = {"margin": 0.0, "low": lo.tolist(), "high": hi.tolist()}
    save_checkpoint(tmp_path / "half.pt", "world", blob)
    blob["state_box"] = None
    save_checkpoint(tmp_path / "nobox.pt", "world", blob)
    outs = {}
    for name in ("half", "nobox"):
        res = run_counterfactual(CounterfactualConfig(str(tmp_path / f"{name}.pt"), str(ip_data), output=str(
            tmp_path / f"{name}.h5"), actions="random", rows=200, truth=True))
        with h5py.File(res.output, "r") as f:
            outs[name] = (f["cf_next_observations"][()], res.summary["errors"])
    assert (outs["half"][0] == outs["nobox"][0]).all() and outs["half"][1] == outs["nobox"][1]
    box = world_from_checkpoint(load_checkpoint(tmp_path / "half.pt", "world")).box
    assert box is not None and not box.inside(torch.as_tensor(outs["half"][0])).all()
