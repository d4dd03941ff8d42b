"""Hostile input across every stage: one line naming the problem, exit code 2, no traceback, no output file."""

import re
from pathlib import Path

import h5py
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from mood_cli.cli.app import app
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import load_dataset, save_dataset
from mood_cli.graphs.format import CausalGraph, load_graph

from .conftest import IP_GRAPH

runner = CliRunner()


def h5_from(ip_data: Path, path: Path, mutate) -> Path:
    save_dataset(load_dataset(ip_data).select(np.arange(50)), path)
    with h5py.File(path, "a") as f:
        mutate(f)
    return path


def replace(key, value):
    def mutate(f):
        del f[key]
        f[key] = value
    return mutate


def setitem(key, index, value):
    def mutate(f):
        f[key][index] = value
    return mutate


DATA_CASES = {
    "truncated": (lambda p, d: p.write_bytes(d.read_bytes()[:3000]), "HDF5"),
    "junk bytes": (lambda p, d: p.write_bytes(b"\x00junk" * 400), "not a readable HDF5"),
    "empty file": (lambda p, d: p.write_bytes(b""), "not a readable HDF5"),
    "missing actions": (lambda p, d: h5_from(d, p, lambda f: f.__delitem__("actions")), "lacks the key"),
    "missing next_observations": (lambda p, d: h5_from(d, p, lambda f: f.__delitem__("next_observations")),
                                  "next_observations"),
    "short rewards": (lambda p, d: h5_from(d, p, replace("rewards", np.ones(7))), "has 7 rows"),
    "NaN observation": (lambda p, d: h5_from(d, p, setitem("observations", (3, 1), np.nan)), "NaN or inf"),
    "inf reward": (lambda p, d: h5_from(d, p, setitem("rewards", 4, np.inf)), "NaN or inf"),
    "string dtype": (lambda p, d: h5_from(d, p, replace("actions", np.array([b"a"] * 50))), "dtype"),
    "group instead of array": (lambda p, d: h5_from(d, p, lambda f: (f.__delitem__("rewards"),
                                                                      f.create_group("rewards"))), "group"),
    "1-D observations": (lambda p, d: h5_from(d, p, replace("observations", np.zeros(50))), "2-D"),
    "next_obs wrong width": (lambda p, d: h5_from(d, p, replace("next_observations", np.zeros((50, 3)))), "shape"),
    "zero rows": (lambda p, d: h5_from(d, p, lambda f: [replace(k, np.zeros((0,) + f[k].shape[1:], f[k].dtype))(f)
                                                        for k in list(f)]), "no transitions"),
}


@pytest.mark.parametrize("case", list(DATA_CASES))
def test_hostile_data_sets(case, ip_data, tmp_path):
    make, needle = DATA_CASES[case]
    bad = tmp_path / "bad.h5"
    make(bad, ip_data)
    out = tmp_path / "flow.pt"
    check(["fit-flow", str(bad), "--graph", str(IP_GRAPH), "--epochs", "1", "-o", str(out)], needle, out)


GRAPH_CASES = {
    "cycle": ("next_cart_vel: [cart_vel, pole_angle, pole_angvel, force]", "next_cart_vel: [next_pole_angvel]\n"
              "  next_pole_angvel: [next_cart_vel]", "cycle"),
    "unknown name": ("reward: [next_pole_angle]", "reward: [next_pole_angel]", "unknown parent"),
    "duplicate edge": ("reward: [next_pole_angle]", "reward: [next_pole_angle, next_pole_angle]", "duplicate edge"),
    "duplicate key": ("reward: [next_pole_angle]", "reward: [next_pole_angle]\n  reward: [next_cart_x]", "twice"),
    "backwards in time": ("force: [cart_x, pole_angle, cart_vel, pole_angvel]", "force: [next_cart_x]", "backwards"),
    "wrong dimensions": (None, "state: [a, b, c]\naction: [f]\nparents:\n  next_a: [a, f]\n  reward: [next_a]\n",
                         "3 state"),
    "python tag": ("action: [force]", "action: !!python/object/apply:os.getcwd []", "not valid YAML"),
}


@pytest.mark.parametrize("case", list(GRAPH_CASES))
def test_hostile_graphs(case, ip_data, tmp_path):
    old, new, needle = GRAPH_CASES[case]
    text = IP_GRAPH.read_text().replace("  next_pole_angvel: [pole_angvel, pole_angle, cart_vel, force]\n", "")
    assert old is None or old in text
    g = tmp_path / "g.yaml"
    g.write_text(new if old is None else text.replace(old, new))
    out = tmp_path / "flow.pt"
    check(["fit-flow", str(ip_data), "--graph", str(g), "--epochs", "1", "-o", str(out)], needle, out)


def test_binary_file_as_graph(ip_data, tmp_path):
    out = tmp_path / "flow.pt"
    check(["fit-flow", str(ip_data), "--graph", str(ip_data), "--epochs", "1", "-o", str(out)], "graph", out)


def crafted(path: Path) -> Path:
    class Evil:
        def __reduce__(self):
            return (exec, ("import os; os.makedirs('/tmp/mood-pwned', exist_ok=True)",))

    torch.save({"format": "mood", "kind": "world", "evil": Evil()}, path)
    return path


CKPT_CASES = {
    "crafted pickle": (crafted, "not a loadable mood checkpoint"),
    "truncated": (lambda p: p.write_bytes(b"PK\x03\x04" + b"\x00" * 50), "not a loadable"),
    "random bytes": (lambda p: p.write_bytes(np.random.default_rng(0).bytes(500)), "not a loadable"),
    "plain tensor": (lambda p: torch.save(torch.zeros(3), p), "not a mood checkpoint"),
    "other stage": (lambda p: torch.save({"format": "mood", "kind": "flow"}, p), "flow checkpoint"),
}


@pytest.mark.parametrize("case", list(CKPT_CASES))
def test_hostile_checkpoints(case, tmp_path):
    make, needle = CKPT_CASES[case]
    ckpt = tmp_path / "world.pt"
    make(ckpt)
    out = tmp_path / "policy.pt"
    check(["train-policy", "--world", str(ckpt), "--episodes", "2", "-o", str(out)], needle, out)
    assert not Path("/tmp/mood-pwned").exists()


def test_other_hostile_arguments(ip_data, ip_world, tmp_path):
    out = tmp_path / "o.h5"
    check(["collect", "--env", "NoSuchEnv-v0", "--episodes", "3", "-o", str(out)], "unknown env id", out)
    check(["collect", "--env", "InvertedPendulum-v5", "--episodes", "0", "-o", str(out)], "at least 1", out)
    check(["split", str(ip_data), "--episodes", "50:9999", "-o", str(out)], "has only", out)
    check(["split", str(ip_data), "--episodes", "9:3", "-o", str(out)], "empty", out)
    check(["split", str(ip_data), "--quality", "best", "-o", str(out)], "unknown --quality", out)
    for rows in ("0", "-5"):
        check(["split", str(ip_data), "--quality", "medium", "--max-rows", rows, "-o", str(out)], "--max-rows", out)
    check(["split", str(ip_data), "--quality", "low", "-o", str(tmp_path)], "is a folder", None)
    check(["split", str(ip_data), "--quality", "low", "-o", str(ip_data)], "also an input", None)
    pt = tmp_path / "f.pt"
    check(["fit-flow", str(ip_data), "--graph", str(IP_GRAPH), "--hidden", "64,x", "-o", str(pt)], "layer sizes", pt)
    if not torch.cuda.is_available():
        check(["fit-flow", str(ip_data), "--graph", str(IP_GRAPH), "--device", "cuda", "-o", str(pt)], "CUDA", pt)
    check(["fit-flow", str(ip_data), "--no-graph", "--graph", str(IP_GRAPH), "-o", str(pt)], "not both", pt)
    check(["train-policy", "--world", str(ip_world), "--algo", "sarsa", "-o", str(pt)], "unknown --algo", pt)
    check(["train-policy", "--env", "InvertedPendulum-v5", "--algo", "ppo", "--ood-terminal", "-o", str(pt)],
          "world model", pt)
    check(["evaluate", "--random"], "--env", None)


def test_policy_evaluated_on_an_env_with_other_dimensions(ip_world, tmp_path):
    pol = tmp_path / "p.pt"
    assert runner.invoke(app, ["train-policy", "--world", str(ip_world), "--episodes", "2", "--batch-episodes", "2",
                               "--eval-every", "2", "--eval-episodes", "1", "--max-steps", "5", "-q", "-o",
                               str(pol)]).exit_code == 0
    check(["evaluate", str(pol), "--env", "Hopper-v5"], "evaluate it on InvertedPendulum-v5", None)


def check(args: list[str], needle: str, out: Path | None) -> None:
    res = runner.invoke(app, args)
    assert res.exit_code == 2, (res.exit_code, res.stderr, res.exception)
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), res.stderr
    assert needle in re.sub(r"/\S+", "<path>", lines[0]), lines[0]  # the message, not a tmp path, says it
    assert "Traceback" not in res.stderr + res.stdout
    if out is not None:
        assert not out.exists()
        assert not list(out.parent.glob(f".{out.name}.*")), "temporary file left behind"


# --- property-based tests of the two loaders -------------------------------------------------------------------

names = st.from_regex(r"[a-z][a-z0-9_]{0,6}", fullmatch=True).filter(lambda n: n != "reward"
                                                                     and not n.startswith("next_"))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(state=st.lists(names, min_size=1, max_size=4, unique=True), n_act=st.integers(1, 2),
       edges=st.lists(st.tuples(st.integers(0, 20), st.integers(0, 20)), max_size=12))
def test_graph_loader_accepts_exactly_the_valid_dags(state, n_act, edges):
    action = [f"act{i}" for i in range(n_act)]
    variables = [*state, *action, *(f"next_{s}" for s in state), "reward"]
    parents: dict[str, list[str]] = {}
    for p, c in edges:
        parents.setdefault(variables[c % len(variables)], []).append(variables[p % len(variables)])
    try:
        g = CausalGraph.from_dict({"state": state, "action": action, "parents": parents})
    except MoodError as exc:
        assert str(exc).startswith("graph ")
        return
    A = g.adjacency()
    assert A.diag().all() and A.shape == (len(variables),) * 2
    order = [v for gen in g.generations() for v in gen]
    pos = {v: i for i, v in enumerate(order)}
    for p, c in g.edges:  # a valid graph is a DAG whose edges go forward in its topological order
        assert pos[p] < pos[c] and p != c
    early = set(state) | set(action)
    assert not any(c in early and p not in early for p, c in g.edges)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(rows=st.integers(1, 30), obs=st.integers(1, 5), act=st.integers(1, 3),
       bad=st.sampled_from(["none", "nan", "rows", "dtype"]), seed=st.integers(0, 1000))
def test_hdf5_reader_round_trips_or_names_the_problem(tmp_path_factory, rows, obs, act, bad, seed):
    rng = np.random.default_rng(seed)
    path = tmp_path_factory.mktemp("h") / "d.h5"
    arrays = {"observations": rng.normal(size=(rows, obs)), "actions": rng.normal(size=(rows, act)),
              "rewards": rng.normal(size=rows), "next_observations": rng.normal(size=(rows, obs)),
              "terminals": rng.random(rows) < 0.2, "timeouts": np.zeros(rows, bool)}
    if bad == "nan":
        arrays["observations"][rng.integers(rows), rng.integers(obs)] = np.nan
    elif bad == "rows":
        arrays["rewards"] = arrays["rewards"][:-1] if rows > 1 else np.ones(2)
    elif bad == "dtype":
        arrays["actions"] = np.array([b"x"] * rows)
    with h5py.File(path, "w") as f:
        for k, v in arrays.items():
            f[k] = v
    if bad == "none":
        d = load_dataset(path)
        assert len(d) == rows and d.obs_dim == obs and d.act_dim == act
        assert np.allclose(d.observations, arrays["observations"], atol=1e-6)
        assert d.episode_index.min() == 0 and (np.diff(d.episode_index) >= 0).all()
    else:
        with pytest.raises(MoodError):
            load_dataset(path)


def test_graph_file_round_trip_through_yaml(tmp_path):
    g = load_graph(IP_GRAPH)
    import yaml
    p = tmp_path / "copy.yaml"
    p.write_text(yaml.safe_dump(g.to_dict()))
    assert load_graph(p).adjacency().equal(g.adjacency())
