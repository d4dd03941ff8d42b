"""Any gymnasium env with Box spaces, a user's own env, learned termination, D4RL files without an env.

The whole chain (collect, split, fit-flow, fit-mapper, train-policy, evaluate) runs at a tiny budget on
envs outside mood's built-in table, each with a derived (or complete) graph; `graph derive` and
`graph check` run on every MuJoCo env gymnasium registers; `collect` writes the same arrays whatever
the thread count.
"""

import json
import subprocess
import sys

import gymnasium as gym
import h5py
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from mood_cli.cli import app
from mood_cli.data.datasets import KEYS, load_dataset
from mood_cli.envs.real import env_facts
from mood_cli.graphs.format import load_graph

from .conftest import IP_GRAPH

pytestmark = pytest.mark.filterwarnings("ignore:.*is out of date.*:DeprecationWarning")

TOY = "tests.toy_env:PointMass-v0"
MUJOCO = sorted(k for k, s in gym.registry.items() if isinstance(s.entry_point, str) and "mujoco" in s.entry_point)
runner = CliRunner()


def cli(*args):
    res = runner.invoke(app, [str(a) for a in args], catch_exceptions=False)
    assert res.exit_code == 0, res.output
    return res.output


def cli_error(*args, needles, out):
    """Bad input through the CLI: exit code 2, one ``error:`` line naming the problem, no output file."""
    res = runner.invoke(app, [str(a) for a in args])
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert res.exit_code == 2 and len(lines) == 1 and lines[0].startswith("error:"), res.stderr + res.stdout
    assert all(n in lines[0] for n in needles), lines[0]
    assert not out.exists()


def run_chain(tmp_path, env_id, episodes, *extra_mapper):
    """collect -> graph derive -> split -> fit-flow -> fit-mapper -> train-policy -> evaluate."""
    d = tmp_path
    cli("--threads", "1", "collect", "--env", env_id, "--episodes", episodes, "--batch-episodes", 2,
        "--episodes-per-update", 2, "-o", d / "data.h5", "-q")
    cli("graph", "derive", "--env", env_id, "-o", d / "graph.yaml")
    cli("split", d / "data.h5", "--episodes", f"0:{episodes}", "-o", d / "train.h5")
    cli("fit-flow", d / "train.h5", "--graph", d / "graph.yaml", "--epochs", 1, "--transforms", 1,
        "--hidden", "8", "-o", d / "flow.pt", "-q")
    out = cli("fit-mapper", d / "train.h5", "--flow", d / "flow.pt", "--epochs", 1, "--hidden", "16",
              "-o", d / "world.pt", "-q", *extra_mapper)
    cli("train-policy", "--world", d / "world.pt", "--episodes", 10, "--batch-episodes", 5, "--eval-every", 10,
        "--eval-episodes", 1, "--max-steps", 20, "-o", d / "policy.pt", "-q")
    cli("evaluate", d / "policy.pt", "--episodes", 2, "--json", d / "eval.json")
    world = torch.load(d / "world.pt", weights_only=True)
    result = json.loads((d / "world" / "result.json").read_text())
    return out, world, result, json.loads((d / "eval.json").read_text())


@pytest.mark.parametrize("env_id, episodes", [("Swimmer-v5", 2), ("Ant-v5", 2), ("InvertedDoublePendulum-v5", 16),
                                              ("Pendulum-v1", 4)])
def test_the_chain_runs_on_gymnasium_envs_outside_the_builtin_table(tmp_path, env_id, episodes):
    out, world, result, ev = run_chain(tmp_path, env_id, episodes)
    facts = env_facts(env_id)
    assert load_dataset(tmp_path / "data.h5").env_id == env_id and world["facts"]["env_id"] == env_id
    assert load_graph(tmp_path / "graph.yaml").state == tuple(facts["state_names"])
    assert ev["env_id"] == env_id and len(ev["returns"]) == 2
    terminals = load_dataset(tmp_path / "train.h5").terminals.any()
    assert result["termination"]["source"] == ("learned" if terminals else "none: the data has no terminal rows")
    assert (world["termination_model"] is not None) == bool(terminals)
    assert f"termination: {result['termination']['source']}" in out


def test_a_users_own_env_by_module_name_with_a_learned_termination(tmp_path):
    out, world, result, ev = run_chain(tmp_path, TOY, 32)
    term = result["termination"]
    assert term["source"] == "learned" and world["termination_model"] is not None
    assert 0 <= term["precision"] <= 1 and 0 <= term["recall"] <= 1 and term["held_out_terminals"] > 0
    assert "precision" in out and "recall" in out and ev["env_id"] == TOY
    log = (tmp_path / "world" / "log.txt").read_text()
    assert log.count("termination learned from") == 1
    from mood_cli.models.worlds import world_from_checkpoint

    w = world_from_checkpoint(world)  # the classifier is rebuilt and used by step()
    s = torch.as_tensor(load_dataset(tmp_path / "train.h5").observations[:64])
    nxt, _, done, _ = w.step(s, torch.zeros(len(s), 1))
    assert torch.equal(done, w.termination_model.terminated(nxt) | ~torch.isfinite(nxt).all(1))


def test_an_env_spec_gives_names_rule_and_graph_names(tmp_path):
    spec = tmp_path / "toy.yaml"
    spec.write_text("env: tests.toy_env:PointMass-v0\nstate: [x, v]\naction: [force]\n"
                    "termination:\n  - {dims: [x], low: -1.0, high: 1.0}\nmax_steps: 100\n")
    facts = env_facts(TOY, str(spec))
    assert facts["state_names"] == ["x", "v"] and facts["termination"] == [{"dims": [0], "low": -1.0, "high": 1.0}]
    cli("graph", "complete", "--env", "PointMass-v0", "--env-module", "tests.toy_env", "--env-spec", spec,
        "-o", tmp_path / "g.yaml")
    g = load_graph(tmp_path / "g.yaml")
    assert g.state == ("x", "v") and g.env == TOY
    cli("graph", "check", tmp_path / "g.yaml", "--env-spec", spec)


def test_a_d4rl_file_without_an_env_goes_through_every_stage(tmp_path, ip_data):
    src = load_dataset(ip_data)
    raw = tmp_path / "d4rl.h5"
    with h5py.File(raw, "w") as f:  # D4RL's own layout: the six keys, no attributes
        for k in KEYS:
            f[k] = getattr(src, k)
    cli_error("fit-mapper", raw, "--kind", "mlp", "--epochs", 1, "-o", tmp_path / "w0.pt",
              needles=("names no env", "--env"), out=tmp_path / "w0.pt")
    cli("split", raw, "--episodes", "0:60", "--env", "InvertedPendulum-v5", "-o", tmp_path / "low.h5")
    assert load_dataset(tmp_path / "low.h5").env_id == "InvertedPendulum-v5"
    cli("fit-flow", tmp_path / "low.h5", "--graph", IP_GRAPH, "--epochs", 1, "--hidden", "8", "-o",
        tmp_path / "flow.pt", "-q")
    cli("fit-mapper", tmp_path / "low.h5", "--flow", tmp_path / "flow.pt", "--epochs", 1, "--hidden", "16",
        "-o", tmp_path / "world.pt", "-q")
    cli("fit-mapper", raw, "--kind", "mlp", "--env", "InvertedPendulum-v5", "--epochs", 1, "--hidden", "16",
        "-o", tmp_path / "mlp.pt", "-q")  # or --env on the raw file itself
    cli("train-policy", "--world", tmp_path / "world.pt", "--episodes", 10, "--batch-episodes", 5,
        "--eval-every", 10, "--eval-episodes", 1, "-o", tmp_path / "policy.pt", "-q")
    cli("train-policy", "--algo", "optidice", "--data", raw, "--env", "InvertedPendulum-v5", "--episodes", 2,
        "--batch-episodes", 1, "--eval-every", 2, "--eval-episodes", 1, "-o", tmp_path / "od.pt", "-q")
    assert "InvertedPendulum-v5: return" in cli("evaluate", tmp_path / "policy.pt", "--episodes", 2)


def test_a_minari_folder_of_any_env_without_an_env_spec_gets_one_from_split(tmp_path):
    from .test_minari import write_minari

    cli("--threads", "1", "collect", "--env", "Pendulum-v1", "--episodes", 2, "-o", tmp_path / "p.h5", "-q")
    folder = write_minari(load_dataset(tmp_path / "p.h5"), tmp_path / "pendulum-minari", "Pendulum-v1")
    meta = folder / "data" / "metadata.json"
    meta.write_text(json.dumps({k: v for k, v in json.loads(meta.read_text()).items() if k != "env_spec"}))
    assert load_dataset(folder).env_id is None
    cli("split", folder, "--episodes", "0:2", "--env", "Pendulum-v1", "-o", tmp_path / "stamped.h5")
    stamped = load_dataset(tmp_path / "stamped.h5")
    assert stamped.env_id == "Pendulum-v1" and len(stamped) == 400


def test_bad_envs_and_env_specs_get_one_line(tmp_path, ip_data):
    out = tmp_path / "d.h5"
    for env, needle in (("CartPole-v1", "Discrete"), ("NoSuchEnv-v0", "unknown env id"),
                        ("no_such_module_xyz:Env-v0", "could not import module")):
        cli_error("collect", "--env", env, "--episodes", 1, "-o", out, needles=(needle, "Box"), out=out)
    bad, g = tmp_path / "bad.yaml", tmp_path / "g.yaml"
    for text, needle in (("state: [x]\n", "names 1 state variables"), ("max_steps: -3\n", "max_steps"),
                         ("termination: [{dims: [q], low: 0, high: 1}]\n", "not a state variable"),
                         ("colour: red\n", "unknown key"), ("[1, 2\n", "valid YAML")):
        bad.write_text(text)
        cli_error("graph", "complete", "--env", TOY, "--env-spec", bad, "-o", g, needles=(needle,), out=g)
    bad.write_text("state: [a, b, c, d]\n")
    cli_error("fit-mapper", ip_data, "--kind", "mlp", "--env-spec", bad, "-o", g, needles=("built-in table",), out=g)
    cli_error("split", ip_data, "--episodes", "0:1", "--env-module", "no_such_module_xyz", "-o", out,
              needles=("could not import module 'no_such_module_xyz'",), out=out)
    cli_error("split", ip_data, "--episodes", "0:1", "--env", "Hopper-v5", "-o", out,
              needles=("collected on InvertedPendulum-v5",), out=out)


def _derive_and_check(tmp_path, env_id):
    out = tmp_path / "g.yaml"
    res = runner.invoke(app, ["graph", "derive", "--env", env_id, "-o", str(out)])
    return res, out


@pytest.mark.parametrize("env_id", MUJOCO)
def test_derive_and_check_every_mujoco_env_gymnasium_registers(tmp_path, env_id):
    res, out = _derive_and_check(tmp_path, env_id)
    if res.exit_code == 2:  # gymnasium itself refuses it (Pusher-v4 needs mujoco < 3): one line, no file
        assert "could not create env" in res.output and not out.exists()
        return
    assert res.exit_code == 0, res.output
    check = runner.invoke(app, ["graph", "check", str(out)])
    assert check.exit_code == 0 and "warning" not in check.output, check.output
    g, facts = load_graph(out), env_facts(env_id)
    assert g.state == tuple(facts["state_names"]) and g.action == tuple(facts["action_names"])
    assert ("(rule 2)" in out.read_text()) == (facts["state_names"][0] != "s0")  # else: the complete DAG
    if env_id.startswith("Ant"):  # a free joint: 5 observed qpos (z + quaternion), 6 qvel, each its own variable
        assert facts["state_names"][:5] == ["root_z", "root_qw", "root_qx", "root_qy", "root_qz"]
        assert {"root_qw", "root_wz", "a0"} <= set(g.parents["next_root_vx"])
        if env_id == "Ant-v5":
            assert "next_cfrc_ext_torso_0" in g.parents and len(facts["state_names"]) == 105


def test_collect_writes_the_same_arrays_whatever_the_thread_count(tmp_path):
    paths = []
    for threads in (1, 2):
        p = tmp_path / f"t{threads}.h5"
        subprocess.run([sys.executable, "-m", "mood_cli", "--threads", str(threads), "collect", "--env",
                        "InvertedPendulum-v5", "--episodes", "300", "-o", str(p), "-q"], check=True, timeout=300)
        paths.append(p)
    a, b = (load_dataset(p) for p in paths)
    for k in ("observations", "actions", "rewards", "next_observations", "terminals", "episode_index"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    versions = json.loads(a.attrs["versions"])
    assert {"torch", "mujoco", "gymnasium", "numpy", "zuko", "h5py"} <= set(versions)
    # the CPU too: another instruction set can give other last bits (docs/environments.md)
    assert versions["cpu"] and versions["cpu_capability"]
    # and the thread count it ran with: one, whatever --threads said
    assert [json.loads(d.attrs["versions"])["torch_threads"] for d in (a, b)] == ["1", "1"]
