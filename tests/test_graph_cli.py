"""`mood graph check / show / derive`: shipped graphs pass, broken ones fail with one line, derive works."""

import subprocess
import sys

import pytest
import yaml
from typer.testing import CliRunner

from mood_cli.cli.app import app
from mood_cli.graphs.check import check_graph
from mood_cli.graphs.derive import derive_graph
from mood_cli.graphs.format import load_graph

from .conftest import ROOT

GRAPHS = ROOT / "graphs"
SHIPPED = {"inverted_pendulum.yaml": "InvertedPendulum-v5", "hopper.yaml": "Hopper-v5",
           "walker.yaml": "Walker2d-v5", "halfcheetah.yaml": "HalfCheetah-v5", "grid.yaml": "mood/Grid15x15-v0"}
MUJOCO = ["InvertedPendulum-v5", "Hopper-v5", "Walker2d-v5", "HalfCheetah-v5"]


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes MUJOCO_LOG.TXT into the working directory on warnings


def cli(*args):
    return CliRunner().invoke(app, ["--threads", "1", *map(str, args)])


def mood(*args, cwd):
    return subprocess.run([sys.executable, "-m", "mood_cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def one_error_line(proc, *needles):
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_check_passes_on_every_shipped_graph(name):
    res = cli("graph", "check", GRAPHS / name)
    assert res.exit_code == 0, res.output
    assert f"valid causal graph for {SHIPPED[name]}" in res.output and "warning" not in res.output
    g = load_graph(GRAPHS / name)
    assert f"edges {len(g.edges)}" in res.output
    assert "generations 4" in res.output  # states -> actions -> next states -> reward (+ next_cell on the grid)
    assert f"    2: {', '.join(g.action)}" in res.output


def test_check_fails_with_one_line_on_a_broken_graph(tmp_path):
    bad = yaml.safe_load((GRAPHS / "hopper.yaml").read_text())
    bad["parents"]["next_z"] = [*bad["parents"]["next_z"], "next_vz"]
    bad["parents"]["next_vz"] = [*bad["parents"]["next_vz"], "next_z"]
    (tmp_path / "cycle.yaml").write_text(yaml.safe_dump(bad))
    one_error_line(mood("graph", "check", tmp_path / "cycle.yaml", cwd=tmp_path), "cycle", "next_z", "next_vz")


def test_check_refuses_a_graph_of_another_env(tmp_path):
    one_error_line(mood("graph", "check", GRAPHS / "hopper.yaml", "--env", "Walker2d-v5", cwd=tmp_path),
                   "11 state and 3 action", "Walker2d-v5 has 17 and 6")


def test_check_needs_an_env(tmp_path):
    g = yaml.safe_load((GRAPHS / "inverted_pendulum.yaml").read_text())
    del g["env"]
    (tmp_path / "g.yaml").write_text(yaml.safe_dump(g))
    one_error_line(mood("graph", "check", tmp_path / "g.yaml", cwd=tmp_path), "names no env", "--env")


def test_check_warns_on_renamed_and_isolated_variables(tmp_path):
    g = {"env": "InvertedPendulum-v5", "state": ["x", "pole_angle", "cart_vel", "pole_angvel"],
         "action": ["force"], "parents": {"next_pole_angle": ["pole_angle", "force"], "reward": ["next_pole_angle"]}}
    (tmp_path / "g.yaml").write_text(yaml.safe_dump(g))
    res = check_graph(load_graph(tmp_path / "g.yaml"), "InvertedPendulum-v5")
    renamed = [w for w in res.warnings if "name(s) differ" in w]
    assert len(renamed) == 1 and "'x' (env: 'cart_x')" in renamed[0]
    isolated = [w for w in res.warnings if w.startswith("isolated")]
    assert len(isolated) == 1 and "x, cart_vel, pole_angvel, next_x, next_cart_vel, next_pole_angvel" in isolated[0]
    out = cli("graph", "check", tmp_path / "g.yaml")
    assert out.exit_code == 0 and out.output.count("warning:") == 2


@pytest.mark.parametrize("env_id", MUJOCO)
def test_derive_writes_a_valid_graph_for_every_mujoco_env(tmp_path, env_id):
    out = tmp_path / "derived.yaml"
    res = cli("graph", "derive", "--env", env_id, "-o", out)
    assert res.exit_code == 0, res.output
    text = out.read_text()
    g = load_graph(out)
    assert g.env == env_id and check_graph(g, env_id).warnings == []
    assert len(g.generations()) == 4
    groups = [ln for ln in text.splitlines() if ln.startswith("  # ")]
    assert sum(ln.startswith("  # Policy") for ln in groups) == 1 and any("Reward" in ln for ln in groups)
    joints = {"InvertedPendulum-v5": 2, "Hopper-v5": 6, "Walker2d-v5": 9, "HalfCheetah-v5": 9}[env_id]
    assert text.count("(rule 2)") == joints  # one commented group per joint
    i = g.variables.index
    A = g.adjacency()
    vel = "cart_vel" if env_id == "InvertedPendulum-v5" else "vpitch"
    assert A[i(f"next_{vel}"), i(g.action[0])] and not A[i(g.action[0]), i(f"next_{vel}")]


def test_derive_reads_the_physics_of_the_model():
    ip = derive_graph("InvertedPendulum-v5").graph
    # the slider is limited to [-1, 1], so the cart position enters the accelerations (the shipped graph omits it)
    assert "cart_x" in ip.parents["next_cart_vel"] and "cart_x" not in load_graph(GRAPHS / "inverted_pendulum.yaml"
                                                                                 ).parents["next_cart_vel"]
    assert ip.parents["reward"] == ("next_pole_angle",)
    walker = derive_graph("Walker2d-v5").graph
    # the two feet are weakly coupled (inverse inertia 0.07), the two hips strongly (0.92)
    assert "foot_left" not in walker.parents["next_vfoot_right"] and "a_foot_left" not in walker.parents[
        "next_vfoot_right"]
    assert "a_thigh_left" in walker.parents["next_vthigh_right"]
    assert set(walker.parents["reward"]) == {"vx", "next_vx", *walker.action, "next_z", "next_pitch"}
    tree = derive_graph("Walker2d-v5", threshold=2.0).graph  # tree relatives only: the legs are apart
    assert not {"thigh_left", "vleg_left", "a_foot_left"} & set(tree.parents["next_vthigh_right"])
    assert {"z", "pitch", "vx", "a_foot_right"} <= set(tree.parents["next_vthigh_right"])
    full = derive_graph("HalfCheetah-v5", threshold=0.0).graph
    assert all(set(full.parents[f"next_{s}"]) == {*full.state, *full.action} for s in full.state)
    cheetah = derive_graph("HalfCheetah-v5").graph
    assert cheetah.parents["reward"] == ("vx", "next_vx", *cheetah.action)  # no healthy term, no termination


@pytest.mark.parametrize("name, env_id", [("hopper.yaml", "Hopper-v5"), ("walker.yaml", "Walker2d-v5"),
                                          ("halfcheetah.yaml", "HalfCheetah-v5")])
def test_shipped_mujoco_graphs_are_the_derived_ones(name, env_id):
    shipped, derived = load_graph(GRAPHS / name), derive_graph(env_id).graph
    assert (shipped.state, shipped.action) == (derived.state, derived.action)
    assert set(shipped.edges) == set(derived.edges)


def test_derive_writes_the_complete_dag_for_a_non_mujoco_env_and_refuses_a_bad_threshold(tmp_path):
    out = tmp_path / "g.yaml"
    assert cli("graph", "derive", "--env", "mood/Grid15x15-v0", "-o", out).exit_code == 0
    assert "not a MuJoCo env" in out.read_text() and len(load_graph(out).edges) == 9 * 8 // 2
    out.unlink()
    one_error_line(mood("graph", "derive", "--env", "Hopper-v5", "--threshold", "-1", "-o", out, cwd=tmp_path),
                   "--threshold")
    assert not out.exists()


@pytest.mark.parametrize("name", ["walker.yaml", "grid.yaml"])
def test_show_draws_a_png(tmp_path, name):
    out = tmp_path / "g.png"
    res = cli("graph", "show", GRAPHS / name, "-o", out)
    assert res.exit_code == 0, res.output
    import matplotlib.image

    img = matplotlib.image.imread(out)
    assert img.shape[0] > 500 and img.shape[1] > 500
    colours = {tuple(px) for px in (img[::7, ::7, :3] * 255).round().astype(int).reshape(-1, 3).tolist()}
    assert {(31, 119, 180), (214, 39, 40), (44, 160, 44)} <= colours  # edges from s, a and s' are drawn


def test_show_refuses_a_non_png_output(tmp_path):
    out = tmp_path / "g.jpg"
    one_error_line(mood("graph", "show", GRAPHS / "grid.yaml", "-o", out, cwd=tmp_path), ".png")
    assert not out.exists()


def test_graph_complete_writes_the_full_lower_triangle(tmp_path):
    """`mood graph complete` writes a valid graph whose adjacency is the full lower triangle."""
    import torch


    out = tmp_path / "complete.yaml"
    res = CliRunner().invoke(app, ["graph", "complete", "--env", "Hopper-v5", "-o", str(out)])
    assert res.exit_code == 0, res.output
    g = load_graph(out)
    D = 2 * 11 + 3 + 1
    assert torch.equal(g.adjacency(), torch.ones(D, D, dtype=torch.bool).tril())
    assert len(g.generations()) == D
    bad = CliRunner().invoke(app, ["graph", "complete", "--env", "NoSuchEnv-v9", "-o", str(tmp_path / "x.yaml")])
    assert bad.exit_code == 2 and "unknown env id" in bad.output and not (tmp_path / "x.yaml").exists()
