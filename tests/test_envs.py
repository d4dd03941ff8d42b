"""The paper's environments: termination rules vs the real envs, the 15x15 grid, state-range splits,
and the whole chain through the CLI at a tiny budget on Hopper, Walker2d, HalfCheetah and the grid."""

import json
from collections import deque

import gymnasium as gym
import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from mood_cli.agents.evaluation import d4rl_score
from mood_cli.cli.app import app
from mood_cli.core.artifacts import load_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.data.datasets import TransitionData, load_dataset, save_dataset
from mood_cli.envs import grid, real
from mood_cli.envs.real import RealEnv, env_facts, make_env
from mood_cli.envs.specs import TerminationRule, env_spec
from mood_cli.stages.collect import CollectConfig, run_collect
from mood_cli.stages.split import SplitConfig, run_split

from .conftest import ROOT

GRID = grid.GRID_ID


# --- termination rules -------------------------------------------------------------------------------

@pytest.mark.parametrize("env_id, steps", [("Hopper-v5", 600), ("Walker2d-v5", 600), ("HalfCheetah-v5", 300),
                                           ("InvertedPendulum-v5", 300)])
def test_termination_rule_agrees_with_the_env_on_real_transitions(env_id, steps):
    rule = env_spec(env_id).termination
    env = make_env(env_id)
    env.action_space.seed(0)
    obs, _ = env.reset(seed=0)
    flags, nexts = [], []
    for t in range(steps):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        flags.append(terminated)
        nexts.append(obs)
        if terminated or truncated:
            obs, _ = env.reset(seed=t + 1)
    env.close()
    ours = TerminationRule(rule)(torch.as_tensor(np.stack(nexts), dtype=torch.float64)).numpy()
    assert (ours == np.array(flags)).all()
    if env_id == "HalfCheetah-v5":
        assert not ours.any()
    else:
        assert ours.sum() >= 5  # random actions end many episodes: the rule was exercised


# --- the grid ----------------------------------------------------------------------------------------

def test_grid_is_registered_with_the_paper_layout():
    env = gym.make(GRID)
    assert env.spec.max_episode_steps == grid.MAX_STEPS
    obs, _ = env.reset(seed=0)
    assert obs.tolist() == [0.0, 0.0, 0.0] and env.observation_space.contains(obs)
    assert env.action_space.shape == (2,) and (env.action_space.low == -1).all()
    assert grid.LAYOUT[0][0] == "S" and grid.LAYOUT[-1][-1] == "G" and all(len(r) == 15 for r in grid.LAYOUT)
    assert grid.START not in grid.OBSTACLES and grid.GOAL not in grid.OBSTACLES
    assert grid.OBSTACLES & set(range(45)) and grid.OBSTACLES - set(range(45))  # unseen and seen obstacles
    facts = env_facts(GRID)
    assert (facts["obs_dim"], facts["act_dim"], facts["max_steps"]) == (3, 2, 200)
    assert facts["state_names"] == ["row", "col", "cell"]


def test_grid_moves_walls_obstacles_and_goal():
    assert [grid.move_of(a) for a in grid.MOVE_ACTIONS] == [grid.LEFT, grid.DOWN, grid.RIGHT, grid.UP]
    assert grid.move_of([0.3, -0.9]) == grid.LEFT and grid.move_of([-0.5, 0.5]) == grid.UP  # tie: the row
    assert grid.move_of([0.0, 0.0]) == grid.DOWN
    assert grid.next_cell(0, grid.RIGHT) == 1 and grid.next_cell(0, grid.DOWN) == 15
    assert grid.next_cell(0, grid.LEFT) == 0 and grid.next_cell(0, grid.UP) == 0  # border
    assert grid.next_cell(14, grid.RIGHT) == 14 and grid.next_cell(210, grid.DOWN) == 210
    wall = 1 * 15 + 3  # (1, 3) is an obstacle: from (1, 2) moving right, and from (0, 3) moving down, stay put
    assert wall in grid.OBSTACLES
    assert grid.next_cell(1 * 15 + 2, grid.RIGHT) == 1 * 15 + 2 and grid.next_cell(3, grid.DOWN) == 3
    env = grid.Grid15x15Env()
    env.reset(options={"cell": 223})
    obs, r, term, trunc, info = env.step(grid.MOVE_ACTIONS[grid.RIGHT])
    assert obs.tolist() == [14.0, 14.0, 224.0] and r == 1.0 and term and not trunc
    env.reset(options={"cell": 222})
    _, r, term, _, _ = env.step([0.2, 0.7])
    assert r == 0.0 and not term and env.cell == 223
    with pytest.raises(ValueError, match="obstacle"):
        env.reset(options={"cell": wall})
    # every free cell is reachable from the start, and the goal in the Manhattan distance
    dist, todo = {0: 0}, deque([0])
    while todo:
        s = todo.popleft()
        for m in range(4):
            t = grid.next_cell(s, m)
            if t not in dist:
                dist[t] = dist[s] + 1
                todo.append(t)
    assert set(dist) == set(grid.free_cells()) and dist[grid.GOAL] == 28


def test_grid_termination_rule_is_at_the_goal():
    rule = env_spec(GRID).termination
    cells = torch.tensor(grid.free_cells())
    obs = torch.stack([cells // 15, cells % 15, cells], 1).float()
    assert TerminationRule(rule)(obs).nonzero().flatten().tolist() == [len(cells) - 1]


def test_grid_layout_is_drawn_in_the_docs():
    doc = (ROOT / "docs" / "environments.md").read_text()
    for row in grid.LAYOUT:
        assert " ".join(row) in doc


def test_exhaustive_grid_data_covers_every_state_action_pair(tmp_path):
    res = run_collect(CollectConfig(GRID, 1, str(tmp_path / "grid.h5"), exhaustive=True, quiet=True))
    d = load_dataset(res.output)
    free = grid.free_cells()
    assert len(d) == res.transitions == 4 * len(free) and d.env_id == GRID
    s = grid.state_index(d.observations)
    moves = np.array([grid.move_of(a) for a in d.actions])
    assert sorted(zip(s.tolist(), moves.tolist(), strict=True)) == [(c, m) for c in free for m in range(4)]
    assert (grid.state_index(d.next_observations) == [grid.next_cell(c, m) for c, m in zip(s, moves,
                                                                                          strict=True)]).all()
    goal = grid.state_index(d.next_observations) == grid.GOAL
    assert (d.terminals == goal).all() and (d.rewards == goal).all() and (d.timeouts == ~goal).all()
    assert (d.step_index == 0).all() and len(np.unique(d.episode_index)) == len(d)
    with pytest.raises(MoodError, match="only mood/Grid15x15-v0"):
        run_collect(CollectConfig("Hopper-v5", 1, str(tmp_path / "h.h5"), exhaustive=True))


def test_split_by_state_range(tmp_path):
    run_collect(CollectConfig(GRID, 1, str(tmp_path / "grid.h5"), exhaustive=True, quiet=True))
    train = run_split(SplitConfig(str(tmp_path / "grid.h5"), str(tmp_path / "train.h5"), states="45:225"))
    test = run_split(SplitConfig(str(tmp_path / "grid.h5"), str(tmp_path / "test.h5"), states="0:45"))
    s_train = grid.state_index(load_dataset(train.output).observations)
    s_test = grid.state_index(load_dataset(test.output).observations)
    assert s_train.min() >= 45 and s_test.max() < 45 and train.transitions + test.transitions == 720
    assert test.transitions == 4 * sum(c < 45 for c in grid.free_cells())
    few = run_split(SplitConfig(str(tmp_path / "grid.h5"), str(tmp_path / "few.h5"), states="45:225", max_rows=50))
    assert few.transitions == 50 and grid.state_index(load_dataset(few.output).observations).min() >= 45
    prov = json.loads(load_dataset(train.output).attrs["provenance"])
    assert prov["config"]["states"] == [45, 225]
    with pytest.raises(MoodError, match="exactly one of"):
        run_split(SplitConfig(str(tmp_path / "grid.h5"), str(tmp_path / "x.h5"), episodes="0:5", states="0:45"))
    with pytest.raises(MoodError, match="no transitions from states"):
        run_split(SplitConfig(str(tmp_path / "test.h5"), str(tmp_path / "x.h5"), states="45:225"))
    n = 4
    hopper = TransitionData(np.zeros((n, 11), np.float32), np.zeros((n, 3), np.float32), np.zeros(n, np.float32),
                            np.zeros((n, 11), np.float32), np.zeros(n, bool), np.ones(n, bool), np.arange(n),
                            np.zeros(n, np.float32), np.zeros(n, np.int64), attrs={"env_id": "Hopper-v5"})
    save_dataset(hopper, tmp_path / "hopper.h5")
    with pytest.raises(MoodError, match="no discrete states: use --episodes"):
        run_split(SplitConfig(str(tmp_path / "hopper.h5"), str(tmp_path / "x.h5"), states="0:45"))
    assert not (tmp_path / "x.h5").exists()


def test_real_env_batch_runs_the_grid():
    env = RealEnv(GRID, 2)
    obs = env.reset(2, seed=0)
    res = env.step(torch.tensor([0, 1]), torch.tensor([[0.0, 1.0], [1.0, 0.0]]))
    assert obs.tolist() == [[0, 0, 0], [0, 0, 0]] and res.obs.tolist() == [[0, 1, 1], [1, 0, 15]]
    env.close()


# --- the whole chain at a tiny budget ------------------------------------------------------------------

def cli(*args):
    res = CliRunner().invoke(app, ["--threads", "1", *map(str, args)])
    assert res.exit_code == 0, f"{args[0]}: {res.output}\n{res.exception!r}"
    return res


def test_d4rl_normalised_score(tmp_path):
    assert d4rl_score("Hopper-v5", 3234.3) == pytest.approx((100.0, 0.0))
    assert d4rl_score("Walker2d-v5", 1.629008, 45.906) == pytest.approx((0.0, 1.0), abs=1e-4)
    assert d4rl_score("HalfCheetah-v5", -280.178953)[0] == pytest.approx(0.0)
    assert d4rl_score("InvertedPendulum-v5", 1000.0) is None
    out = cli("evaluate", "--random", "--env", "Hopper-v5", "--episodes", 2, "--json", tmp_path / "e.json").output
    ev = json.loads((tmp_path / "e.json").read_text())
    assert ev["d4rl_score"] == pytest.approx(100 * (ev["mean"] + 20.272305) / 3254.572305)
    assert ev["d4rl_score_se"] == pytest.approx(100 * ev["se"] / 3254.572305)
    assert f"D4RL-normalised score {ev['d4rl_score']:.1f} +- {ev['d4rl_score_se']:.1f}" in out
    assert "D4RL" not in cli("evaluate", "--random", "--env", "InvertedPendulum-v5", "--episodes", 2).output


def test_scores_rounding_to_zero_print_without_a_minus_sign(tmp_path):
    out = cli("evaluate", "--random", "--env", "Walker2d-v5", "--episodes", 2, "--json", tmp_path / "e.json").output
    score = json.loads((tmp_path / "e.json").read_text())["d4rl_score"]
    assert -0.05 < score < 0  # a random Walker2d policy: a score that rounds to -0.0 ...
    assert "D4RL-normalised score 0.0 +- " in out and "-0.0" not in out  # ... is printed as 0.0


@pytest.mark.slow
@pytest.mark.parametrize("env_id, graph", [("Hopper-v5", "hopper.yaml"), ("Walker2d-v5", "walker.yaml"),
                                           ("HalfCheetah-v5", "halfcheetah.yaml"), (GRID, "grid.yaml")])
def test_pipeline_on_each_env(tmp_path, env_id, graph):
    r = tmp_path / "run"
    if env_id == GRID:  # the paper's grid experiment: every pair with s >= 45 to train, s < 45 to test
        run_collect(CollectConfig(GRID, 1, str(r / "data.h5"), exhaustive=True, quiet=True))
        run_split(SplitConfig(str(r / "data.h5"), str(r / "low.h5"), states="45:225"))
        run_split(SplitConfig(str(r / "data.h5"), str(r / "test.h5"), states="0:45"))
    else:
        cli("collect", "--env", env_id, "--episodes", 20, "--seed", 0, "-o", r / "data.h5", "-q")
        cli("split", r / "data.h5", "--episodes", "0:15", "-o", r / "low.h5")
        cli("split", r / "data.h5", "--episodes", "15:20", "--max-rows", 100, "-o", r / "test.h5")
    cli("fit-flow", r / "low.h5", "--graph", ROOT / "graphs" / graph, "--epochs", 1, "--hidden", "8,8",
        "-o", r / "flow.pt", "-q")
    out = cli("fit-mapper", r / "low.h5", "--flow", r / "flow.pt", "--epochs", 1, "--hidden", "8,8",
              "--test", r / "test.h5", "-o", r / "world.pt", "-q")
    assert "copy-state" in out.output
    cli("train-policy", "--world", r / "world.pt", "--episodes", 4, "--batch-episodes", 2, "--eval-every", 4,
        "--eval-episodes", 1, "--max-steps", 20, "--seed", 0, "-o", r / "policy.pt", "-q")
    cli("evaluate", r / "policy.pt", "--episodes", 2, "--json", r / "eval.json")

    facts = env_facts(env_id)
    flow = load_checkpoint(r / "flow.pt", "flow")
    D = 2 * facts["obs_dim"] + facts["act_dim"] + 1
    assert flow["adjacency"].shape == (D, D)
    world = load_checkpoint(r / "world.pt", "world")
    assert world["facts"]["termination"] == facts["termination"]  # the env's own rule travels with the model
    ev = json.loads((r / "eval.json").read_text())
    assert ev["env_id"] == env_id and ev["episodes"] == 2 and all(np.isfinite(ev["returns"]))
    ref = env_spec(env_id).d4rl_reference
    assert ("d4rl_score" in ev) == (ref is not None)
    if ref is not None:
        assert ev["d4rl_score"] == pytest.approx(100 * (ev["mean"] - ref[0]) / (ref[1] - ref[0]))


def test_halfcheetah_makes_no_mujoco_log_and_no_known_warning(tmp_path, monkeypatch, capfd):
    """gymnasium's half_cheetah.xml trips MuJoCo 4's settotalmass deprecation once per instance;
    mood must neither print it nor leave MUJOCO_LOG.TXT in the user's directory."""
    monkeypatch.chdir(tmp_path)
    env = make_env("HalfCheetah-v5")
    env.close()
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    assert "settotalmass" not in capfd.readouterr().err


def test_other_mujoco_warnings_still_reach_stderr(capsys):
    real._mujoco_warning("Nan, Inf or huge value in QACC at DOF 0")
    assert "MuJoCo warning: Nan, Inf or huge value in QACC" in capsys.readouterr().err
