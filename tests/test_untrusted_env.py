"""A file from someone else cannot make mood import a module: an env id ``MODULE:EnvId`` recorded in a data set,
a checkpoint, a Minari folder, a run folder or a graph is refused (one error line, exit 2, nothing written)
unless the user names that module; named, the module is imported and the stage runs.

Each case puts ``payload.py`` in the working directory, a module that would leave a marker file if imported,
and stamps ``payload:InvertedPendulum-v5`` into the input.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import h5py
import pytest
import torch
import yaml

from mood_cli.stages.train_policy import TrainPolicyConfig, run_train_policy

from .conftest import IP_GRAPH
from .test_cli import assert_clean_error, mood
from .test_minari import write_minari

HOSTILE = "payload:InvertedPendulum-v5"
PAYLOAD = "from pathlib import Path\nPath('imported.marker').write_text('payload ran')\n"


@pytest.fixture()
def cwd(tmp_path) -> Path:
    (tmp_path / "payload.py").write_text(PAYLOAD)
    return tmp_path


def stamped_data(ip_data: Path, path: Path) -> Path:
    shutil.copy(ip_data, path)
    with h5py.File(path, "a") as f:
        f.attrs["env_id"] = HOSTILE
    return path


def stamped_checkpoint(src: Path, path: Path, edit) -> Path:
    blob = torch.load(src, weights_only=True)
    edit(blob)
    torch.save(blob, path)
    return path


def refused(proc, cwd: Path, out: Path | None = None) -> None:
    assert_clean_error(proc, "payload", "--env-module payload", out=out)
    assert not (cwd / "imported.marker").exists(), "the payload module was imported"


@pytest.fixture(scope="module")
def policy(ip_world, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("policy") / "pi.pt"
    run_train_policy(TrainPolicyConfig(world=str(ip_world), algo="reinforce", episodes=10, eval_every=10,
                                       eval_episodes=1, output=str(out), quiet=True))
    return out


def test_a_data_set_naming_a_module_is_refused_until_named(ip_data, cwd):
    data = stamped_data(ip_data, cwd / "data.h5")
    out = cwd / "mlp.pt"
    refused(mood("fit-mapper", data, "--kind", "mlp", "--epochs", "1", "--hidden", "8", "-q", "-o", out, cwd=cwd),
            cwd, out)
    refused(mood("train-policy", "--algo", "optidice", "--data", data, "--episodes", "1", "-q", "-o", out, cwd=cwd),
            cwd, out)
    proc = mood("fit-mapper", data, "--kind", "mlp", "--epochs", "1", "--hidden", "8", "-q", "-o", out,
                "--env-module", "payload", cwd=cwd)
    assert proc.returncode == 0, proc.stderr
    assert (cwd / "imported.marker").exists() and out.exists()  # named: imported, and the stage ran


def test_a_world_or_policy_checkpoint_naming_a_module_is_refused(ip_world, policy, ip_data, cwd):
    def env(blob):
        blob["facts"]["env_id"] = HOSTILE

    world = stamped_checkpoint(ip_world, cwd / "world.pt", env)
    out = cwd / "pi.pt"
    refused(mood("train-policy", "--world", world, "--episodes", "2", "-q", "-o", out, cwd=cwd), cwd, out)
    refused(mood("counterfactual", world, stamped_data(ip_data, cwd / "d.h5"), "--rows", "5", "-o", cwd / "cf.h5",
                 cwd=cwd), cwd, cwd / "cf.h5")
    pi = stamped_checkpoint(policy, cwd / "policy.pt", lambda b: b.__setitem__("env_id", HOSTILE))
    refused(mood("evaluate", pi, "--episodes", "1", "--json", cwd / "e.json", cwd=cwd), cwd, cwd / "e.json")


def test_a_flow_checkpoint_naming_a_module_is_refused(ip_data, tmp_path, cwd):
    """fit-mapper takes the env from the flow where the data set names none (a D4RL file)."""
    from mood_cli.stages.fit_flow import FitFlowConfig, run_fit_flow

    bare = cwd / "bare.h5"
    shutil.copy(ip_data, bare)
    with h5py.File(bare, "a") as f:
        del f.attrs["env_id"]
    flow = tmp_path / "flow.pt"
    run_fit_flow(FitFlowConfig(str(bare), str(flow), str(IP_GRAPH), epochs=1, hidden=(8, 8), quiet=True))
    hostile = stamped_checkpoint(flow, cwd / "flow.pt", lambda b: b.__setitem__("env_id", HOSTILE))
    out = cwd / "world.pt"
    refused(mood("fit-mapper", bare, "--flow", hostile, "--epochs", "1", "--hidden", "8", "-q", "-o", out, cwd=cwd),
            cwd, out)


def test_a_minari_folder_naming_a_module_is_refused(ip_data, cwd):
    from mood_cli.data.datasets import load_dataset

    folder = write_minari(load_dataset(ip_data), cwd / "minari")
    meta = folder / "data" / "metadata.json"
    meta.write_text(meta.read_text().replace('\\"id\\": \\"InvertedPendulum-v5\\"', f'\\"id\\": \\"{HOSTILE}\\"'))
    assert HOSTILE in meta.read_text()
    out = cwd / "mlp.pt"
    refused(mood("fit-mapper", folder, "--kind", "mlp", "--epochs", "1", "-q", "-o", out, cwd=cwd), cwd, out)


def test_a_run_folder_or_graph_naming_a_module_is_refused(policy, cwd):
    run = cwd / "run"
    shutil.copytree(policy.with_suffix(""), run)
    config = yaml.safe_load((run / "config.yaml").read_text())
    config["env_id"] = HOSTILE
    (run / "config.yaml").write_text(yaml.safe_dump(config))
    refused(mood("report", run, "-o", cwd / "report", cwd=cwd), cwd)
    assert not (cwd / "report" / "results.md").exists()
    graph = yaml.safe_load(IP_GRAPH.read_text())
    graph["env"] = HOSTILE
    (cwd / "g.yaml").write_text(yaml.safe_dump(graph))
    refused(mood("graph", "check", cwd / "g.yaml", cwd=cwd), cwd)


def test_the_working_directory_leaves_the_import_path(monkeypatch, tmp_path):
    """A named module is imported from the working directory, which is not left on sys.path after."""
    import sys

    from mood_cli.envs.real import import_named_module

    (tmp_path / "named_env_module_x.py").write_text("VALUE = 3\n")
    monkeypatch.chdir(tmp_path)
    before = list(sys.path)
    import_named_module("named_env_module_x")
    assert sys.modules["named_env_module_x"].VALUE == 3 and sys.path == before
