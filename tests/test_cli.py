"""Bad input: one line naming the problem and the fix, exit code 2, no traceback, no output file."""

import re
import subprocess
import sys

import h5py
import numpy as np
import pytest
import torch

from mood_cli.data.datasets import load_dataset, save_dataset

from .conftest import IP_GRAPH


def mood(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "mood_cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def assert_clean_error(proc, *needles, out=None):
    assert proc.returncode == 2, proc.stderr + proc.stdout
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), proc.stderr
    message = re.sub(r"/\S+", "<path>", lines[0])  # match the message, not a tmp path named after the test
    for n in needles:
        assert n in message, lines[0]
    if out is not None:
        assert not out.exists()
        assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}.")]


@pytest.fixture()
def nan_data(ip_data, tmp_path):
    p = tmp_path / "nan.h5"
    save_dataset(load_dataset(ip_data), p)
    with h5py.File(p, "a") as f:
        f["actions"][3, 0] = np.nan
    return p


def test_missing_data_file(tmp_path):
    out = tmp_path / "flow.pt"
    assert_clean_error(mood("fit-flow", tmp_path / "nope.h5", "--graph", IP_GRAPH, "-o", out), "does not exist",
                       out=out)


def test_corrupt_hdf5(tmp_path):
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"\x89HDF\r\n garbage" * 100)
    out = tmp_path / "low.h5"
    assert_clean_error(mood("split", bad, "--quality", "low", "-o", out), "not a readable HDF5", out=out)


def test_nan_in_data(nan_data, tmp_path):
    out = tmp_path / "flow.pt"
    assert_clean_error(mood("fit-flow", nan_data, "--graph", IP_GRAPH, "-o", out), "NaN", "actions", out=out)


def test_graph_with_a_cycle(ip_data, tmp_path):
    g = tmp_path / "cyc.yaml"
    g.write_text(IP_GRAPH.read_text().replace("reward: [next_pole_angle]",
                                              "reward: [next_pole_angle]\n  next_cart_x: [next_cart_vel]\n"
                                              "  next_cart_vel: [next_cart_x]").replace(
        "  next_cart_x: [cart_x, cart_vel, force]\n", "").replace(
        "  next_cart_vel: [cart_vel, pole_angle, pole_angvel, force]\n", ""))
    out = tmp_path / "flow.pt"
    assert_clean_error(mood("fit-flow", ip_data, "--graph", g, "-o", out), "cycle", out=out)


def test_graph_with_wrong_dimensions(ip_data, tmp_path):
    g = tmp_path / "small.yaml"
    g.write_text("state: [x, v]\naction: [f]\nparents:\n  next_x: [x, v]\n  reward: [next_x]\n")
    out = tmp_path / "flow.pt"
    assert_clean_error(mood("fit-flow", ip_data, "--graph", g, "-o", out), "2 state", "4 and 1", out=out)


def test_unknown_env_id(tmp_path):
    out = tmp_path / "d.h5"
    assert_clean_error(mood("collect", "--env", "Pendulumm-v9", "--episodes", 2, "-o", out), "unknown env id",
                       out=out)


def test_checkpoint_of_the_wrong_stage(ip_world, tmp_path):
    out = tmp_path / "p.pt"
    assert_clean_error(mood("evaluate", ip_world), "world checkpoint", "policy checkpoint")
    assert_clean_error(mood("train-policy", "--world", ip_world.parent / "flow.pt", "-o", out), "flow", out=out)


def test_crafted_pickle_is_refused_without_running(tmp_path):
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (open, (str(marker), "w"))

    evil = tmp_path / "evil.pt"
    torch.save({"format": "mood", "kind": "policy", "x": Evil()}, evil)
    assert_clean_error(mood("evaluate", evil), "not a loadable mood checkpoint")
    assert not marker.exists()


def test_flow_from_other_data_is_refused(ip_data, ip_world, tmp_path):
    other = tmp_path / "other.h5"
    d = load_dataset(ip_data)
    save_dataset(d.select(np.arange(len(d) // 2)), other)
    out = tmp_path / "w.pt"
    assert_clean_error(mood("fit-mapper", other, "--flow", ip_world.parent / "flow.pt", "-o", out),
                       "another data set", out=out)


def test_bad_split_range(ip_data, tmp_path):
    out = tmp_path / "s.h5"
    assert_clean_error(mood("split", ip_data, "--episodes", "5:x", "-o", out), "START:STOP", out=out)
