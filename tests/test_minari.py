"""Minari data set folders read as transition data sets (h5py only, no minari package)."""

import json

import gymnasium as gym
import h5py
import numpy as np
import pytest
import torch

from mood_cli.core.artifacts import sha256_file
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import TransitionData, load_dataset
from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow

from .conftest import IP_GRAPH
from .test_cli import assert_clean_error, mood


def write_minari(d: TransitionData, folder, env_id="InvertedPendulum-v5"):
    """Write ``d`` in Minari's HDF5 layout: ``folder/data/{main_data.hdf5, metadata.json}``."""
    data = folder / "data"
    data.mkdir(parents=True)
    starts = np.flatnonzero(d.step_index == 0).tolist() + [len(d)]
    with h5py.File(data / "main_data.hdf5", "w") as f:
        for i, (a, b) in enumerate(zip(starts[:-1], starts[1:], strict=True)):
            g = f.create_group(f"episode_{i}")
            g["observations"] = np.concatenate([d.observations[a:b], d.next_observations[b - 1:b]])
            g["actions"] = d.actions[a:b]
            g["rewards"] = d.rewards[a:b].astype(np.float64)
            g["terminations"] = d.terminals[a:b]
            g["truncations"] = d.timeouts[a:b]
            g.attrs["id"] = i
    meta = {"dataset_id": "mood/test-v0", "total_episodes": len(starts) - 1, "total_steps": len(d),
            "data_format": "hdf5", "env_spec": gym.spec(env_id).to_json()}
    (data / "metadata.json").write_text(json.dumps(meta))
    return folder


@pytest.fixture()
def minari_folder(ip_data, tmp_path):
    return write_minari(load_dataset(ip_data), tmp_path / "ip-minari")


def test_minari_folder_reads_as_the_same_transitions(ip_data, minari_folder):
    ref = load_dataset(ip_data)
    for path in (minari_folder, minari_folder / "data"):
        d = load_dataset(path)
        for k in ("observations", "actions", "rewards", "next_observations", "terminals", "timeouts",
                  "episode_index", "step_index"):
            assert np.array_equal(getattr(d, k), getattr(ref, k)), k
        assert np.allclose(d.episode_return, ref.episode_return, atol=1e-3)
        assert d.env_id == "InvertedPendulum-v5" and d.attrs["dataset_id"] == "mood/test-v0"


def test_minari_folder_hash_covers_every_file(minari_folder):
    before = sha256_file(minari_folder)
    assert sha256_file(minari_folder) == before
    meta = minari_folder / "data" / "metadata.json"
    meta.write_text(meta.read_text().replace("mood/test-v0", "mood/test-v1"))
    assert sha256_file(minari_folder) != before


def test_stages_take_a_minari_folder(minari_folder, tmp_path):
    out = tmp_path / "first.h5"
    proc = mood("split", minari_folder, "--episodes", "0:60", "-o", out)
    assert proc.returncode == 0, proc.stderr
    part = load_dataset(out)
    assert part.episode_index.max() == 59 and part.env_id == "InvertedPendulum-v5"
    assert json.loads(part.attrs["provenance"])["inputs"]["data"]["sha256"] == sha256_file(minari_folder)
    flow = tmp_path / "flow.pt"
    run_fit_flow(FitFlowConfig(str(minari_folder), str(flow), str(IP_GRAPH), epochs=1, hidden=(16, 16),
                               quiet=True))
    assert torch.load(flow, weights_only=True)["data_sha256"] == sha256_file(minari_folder)
    inside = minari_folder / "data" / "flow.pt"
    with pytest.raises(MoodError, match="inside the input folder"):
        run_fit_flow(FitFlowConfig(str(minari_folder), str(inside), str(IP_GRAPH), epochs=1, quiet=True))
    assert not inside.exists()


def test_a_folder_that_is_not_minari_is_one_error_line(tmp_path):
    (tmp_path / "empty").mkdir()
    out = tmp_path / "low.h5"
    assert_clean_error(mood("split", tmp_path / "empty", "--quality", "low", "-o", out),
                       "without main_data.hdf5", out=out)


@pytest.mark.parametrize("mutate, message", [
    (lambda g: (g.__delitem__("observations"), g.create_group("observations")), "Dict or Tuple space"),
    (lambda g: g.__delitem__("truncations"), "lacks 'truncations'"),
    (lambda g: (g.__delitem__("actions"), g.create_dataset("actions", data=np.zeros(3, dtype=np.int64))),
     "Discrete action space"),
    (lambda g: (g.__delitem__("rewards"), g.create_dataset("rewards", data=np.ones(2))), r"T \+ 1 observations"),
])
def test_bad_minari_episodes_give_one_clear_error(minari_folder, mutate, message):
    with h5py.File(minari_folder / "data" / "main_data.hdf5", "a") as f:
        mutate(f["episode_3"])
    with pytest.raises(MoodError, match=message):
        load_dataset(minari_folder)
