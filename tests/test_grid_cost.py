"""scripts/grid_cost.py: single-thread hours per env and stage from the run folders, scaled to a preset."""

import importlib.util
import json
import subprocess
import sys

import yaml

from .conftest import ROOT

spec = importlib.util.spec_from_file_location("grid_cost", ROOT / "scripts" / "grid_cost.py")
grid_cost = importlib.util.module_from_spec(spec)
spec.loader.exec_module(grid_cost)


def run_folder(path, config, wall, metrics=None, log=""):
    path.mkdir(parents=True)
    (path / "config.yaml").write_text(yaml.safe_dump(config))
    (path / "result.json").write_text(json.dumps({"wall_s": wall}))
    (path / "log.txt").write_text(log)
    if metrics is not None:  # one row per 100 episodes
        rows = "".join(f"{w},{100 * i}\n" for i, w in enumerate(metrics))
        (path / "metrics.csv").write_text("wall_s,episodes\n" + rows)


def grid(tmp_path):
    root = tmp_path / "fast"
    run_folder(root / "Hopper" / "data", {"env": "Hopper-v5", "episodes": 3000, "exhaustive": False}, 36.0)
    run_folder(root / "Hopper" / "models" / "flow-crl-low", {"transforms": 5, "epochs": 100}, 360.0)
    run_folder(root / "Hopper" / "models" / "world-mopo-low", {"kind": "mopo", "epochs": 50}, 180.0)
    ppo = {"algo": "ppo", "env": None, "episodes": 1500}
    # resumed by an older mood after 100 episodes: its clock restarted at 0, so the run took 200 + 150 s
    run_folder(root / "Hopper" / "ppo-low" / "MOOD-CRL" / "seed0", ppo, 150.0, metrics=[100, 200, 50, 150],
               log="[      0.1s] resumed after 100 episodes\n")
    # the same, where the restarted clock never fell below the kept row's: 100 + 400 s
    run_folder(root / "Hopper" / "ppo-low" / "MOOD-CRL" / "seed2", ppo, 400.0, metrics=[100, 300, 400],
               log="[      0.1s] resumed after 0 episodes\n")
    # resumed by this mood: the clock continued, nothing to add
    run_folder(root / "Hopper" / "ppo-medium" / "MOOD-CRL" / "seed0", ppo, 450.0, metrics=[100, 200, 450],
               log="[    200.3s] resumed after 100 episodes\n")
    run_folder(root / "Hopper" / "online-ppo" / "seed0", {"algo": "ppo", "env": "Hopper-v5", "episodes": 1500}, 72.0)
    (root / "Hopper" / "ppo-low" / "MOOD-CRL" / "seed1").mkdir()  # unfinished: no result.json, not counted
    return root


def test_stages_are_summed_and_scaled_by_the_workflow_configs_budgets(tmp_path, capsys):
    table = grid_cost.cost(str(grid(tmp_path)))
    assert {k: [s for s, _ in v] for k, v in table["Hopper"].items()} == {
        "collect": [36.0], "flow": [360.0], "mopo": [180.0], "ppo": [350.0, 500.0, 450.0], "online-ppo": [72.0]}
    paper = grid_cost.preset_budgets("paper")
    assert paper["flow_epochs"] == 2000 and paper["ppo_episodes"] == 3000
    assert grid_cost.preset_budgets("fast")["mapper_epochs"] == 50
    grid_cost.main([str(tmp_path / "fast"), "--scale-to", "paper"])
    out = capsys.readouterr().out
    assert "| Hopper | flow | 1 | 0.10 | 2.0 |" in out  # 360 s at 100 epochs -> 7200 s at 2000
    assert "| Hopper | ppo | 3 | 0.36 | 0.7 |" in out  # 1300 s at 1500 episodes -> 2600 s at 3000
    # 36 + 360 + 180 + 1300 + 72 = 1948 s; at paper budgets 36 + 7200 + 3600 + 2600 + 144 = 13580 s
    assert "| Hopper | **all** | 7 | **0.54** | **3.8** |" in out


def test_replicates_add_up_under_their_env_with_the_accuracy_runs(tmp_path, capsys):
    """The workflow's layout: ENV/rR/... per replicate, the MLP-next worlds and eval-model's run folders."""
    root = tmp_path / "fast"
    for r in (0, 1):
        rep = root / "InvertedPendulum" / f"r{r}"
        run_folder(rep / "models" / "flow-crl-low", {"transforms": 5, "epochs": 100}, 100.0)
        run_folder(rep / "models" / "world-mlp-next-low", {"kind": "mlp", "target": "next", "epochs": 50}, 50.0)
        run_folder(rep / "eval-low_run", {"worlds": ["MLP=w.pt"], "horizons": [1, 5], "data": "low.h5"}, 30.0)
        run_folder(rep / "reinforce-low" / "MOOD-CRL" / f"seed{r}", {"algo": "reinforce", "env": None,
                                                                    "episodes": 1000}, 200.0)
    table = grid_cost.cost(str(root))
    assert list(table) == ["InvertedPendulum"]
    assert {k: [s for s, _ in v] for k, v in table["InvertedPendulum"].items()} == {
        "flow": [100.0, 100.0], "mlp-next": [50.0, 50.0], "eval-model": [30.0, 30.0], "reinforce": [200.0, 200.0]}
    grid_cost.main([str(root), "--scale-to", "paper"])
    out = capsys.readouterr().out
    assert "| InvertedPendulum | eval-model | 2 | 0.02 | 0.0 |" in out  # not scaled: no budget
    assert "| InvertedPendulum | mlp-next | 2 | 0.03 | 0.6 |" in out  # 100 s at 50 epochs -> 2000 s at 1000


def test_bad_input_is_one_line_and_exit_2(tmp_path):
    root = grid(tmp_path)
    (tmp_path / "empty").mkdir()
    broken = tmp_path / "broken"
    run_folder(broken / "Hopper" / "data", {}, 1.0)
    (broken / "Hopper" / "data" / "config.yaml").write_text("env: [unclosed\n")
    (root / "Hopper" / "models" / "flow-crl-low" / "config.yaml").write_text("just: text\n")
    cases = (([str(tmp_path / "none")], "is not a folder"), ([str(tmp_path / "empty")], "holds no finished runs"),
             ([str(root)], "is not a finished mood run"), ([str(root), "--scale-to", "slow"], "no preset"),
             ([str(broken)], "is not YAML"))
    for args, says in cases:
        proc = subprocess.run([sys.executable, str(ROOT / "scripts" / "grid_cost.py"), *args],
                              capture_output=True, text=True)
        assert proc.returncode == 2 and proc.stdout == "", args
        assert len(proc.stderr.strip().splitlines()) == 1 and says in proc.stderr, proc.stderr
