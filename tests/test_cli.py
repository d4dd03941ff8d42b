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


# --- the command line is generated from the stage configs --------------------------------------------------------

def _commands():
    import typer.main

    from mood_cli.cli.app import app
    from mood_cli.cli.options import CONFIG_OF

    group = typer.main.get_command(app)
    return [(name, group.commands[name], cls) for name, cls in CONFIG_OF.items()]


def test_every_option_agrees_with_its_config_field_in_name_default_and_help():
    from dataclasses import fields

    from mood_cli.cli.options import cli_default, cli_fields, parse_value
    from mood_cli.core.config import NO_DEFAULT, default_of

    commands = _commands()
    assert {name for name, _, _ in commands} >= {"collect", "split", "fit-flow", "fit-mapper", "train-policy",
                                                  "evaluate", "report", "grid-errors"}
    for name, command, cls in commands:
        params = {p.name: p for p in command.params}
        by_field = {f.name: f for f in cli_fields(cls)}
        assert set(params) == set(by_field), f"{name}: options {sorted(set(params) ^ set(by_field))} differ"
        for f in fields(cls):
            if f.name not in params:
                continue
            p = params[f.name]
            assert p.help == f.metadata["help"], f"{name} {f.name}: help differs"
            if default_of(f) is NO_DEFAULT:
                assert p.required, f"{name} {f.name}: a field without a default is a required option"
                continue
            assert p.default == cli_default(f), f"{name} {f.name}: CLI default {p.default!r}"
            assert parse_value(f, p.default) == default_of(f), f"{name} {f.name}: default {p.default!r} " \
                                                               f"does not parse to {default_of(f)!r}"


def test_every_algorithm_hyper_parameter_is_an_option_of_train_policy():
    from dataclasses import fields

    from mood_cli.agents.configs import ALGO_CONFIGS
    from mood_cli.core.config import overrides
    from mood_cli.stages.configs import TrainPolicyConfig

    sets = {f.metadata["sets"] for f in fields(TrainPolicyConfig) if "sets" in f.metadata}
    for algo, cls in ALGO_CONFIGS.items():
        assert {f.name for f in fields(cls)} <= sets, algo
    cfg = TrainPolicyConfig(algo="ppo", ppo_clip=0.1, ppo_epochs=4, critic_lr=1e-3, hidden=(8,))
    assert overrides(cfg) == {"clip": 0.1, "epochs": 4, "critic_lr": 1e-3, "hidden": (8,)}


@pytest.mark.parametrize("args, needles", [
    (["train-policy", "--env", "InvertedPendulum-v5", "--algo", "ppo", "--alpha", "0.2"],
     ["--alpha applies to --algo optidice only"]),
    (["train-policy", "--env", "InvertedPendulum-v5", "--algo", "reinforce", "--ppo-clip", "0.1"],
     ["--ppo-clip applies to --algo ppo only"]),
    (["train-policy", "--env", "InvertedPendulum-v5", "--algo", "ppo", "--max-steps", "30"],
     ["--max-steps and --step apply to training in a --world"]),
    (["train-policy", "--env", "InvertedPendulum-v5", "--algo", "ppo", "--step", "eager"],
     ["--step apply to training in a --world"]),
    (["train-policy", "--env", "InvertedPendulum-v5", "--algo", "ppo", "--fused"],
     ["--step apply to training in a --world"]),
    (["train-policy", "--env", "InvertedPendulum-v5", "--hidden", "64,x"], ["comma-separated integers"]),
])
def test_an_option_that_does_not_apply_is_one_error_line(args, needles, tmp_path):
    out = tmp_path / "p.pt"
    assert_clean_error(mood(*args, "-o", out), *needles, out=out)


def test_mopo_options_with_the_flow_kind_are_refused(ip_world, ip_data, tmp_path):
    out = tmp_path / "w.pt"
    assert_clean_error(mood("fit-mapper", ip_data, "--flow", ip_world.parent / "flow.pt", "--mopo-penalty", 2,
                            "-o", out), "--mopo-penalty applies to --kind mopo only", out=out)
    assert_clean_error(mood("fit-mapper", ip_data, "--kind", "mopo", "--hidden", "8,8", "-o", out),
                       "--hidden applies to --kind flow or --kind mlp only", out=out)


_SEEN: list = []


def _record(cfg):
    """A stage for the builder's test: it records its config and returns it."""
    _SEEN.append(cfg)
    return cfg


def test_the_builder_handles_every_kind_of_option(tmp_path):
    """Flags with custom names, optional values, on/off pairs, repeatable parsed options, variadic arguments."""
    from dataclasses import dataclass, field

    import typer
    from typer.testing import CliRunner

    from mood_cli.cli.options import config_command

    @dataclass
    class Demo:
        worlds: list[str] = field(default_factory=list, metadata={"help": "WORLD...", "argument": True})
        output: str = field(default="o.txt", metadata={"help": "out", "flags": ("-o", "--output")})
        sizes: tuple[int, ...] = field(default=(4, 4), metadata={"help": "sizes", "parse": "sizes"})
        cut: float | None = field(default=None, metadata={"help": "cut"})
        quiet: bool = field(default=False, metadata={"help": "q", "flags": ("--quiet", "-q")})
        boot: bool | None = field(default=None, metadata={"help": "b", "flags": ("--boot/--no-boot",)})
        do: list[tuple[str, float]] = field(default_factory=list, metadata={
            "help": "NAME=VALUE", "multiple": True, "parse": "assignment", "flags": ("--do",)})

    seen = _SEEN
    demo = typer.Typer()

    @config_command(demo, "demo", Demo, run="tests.test_cli:_record")
    def run(cfg: Demo, res: Demo) -> None:
        """A demo."""
        assert res is cfg  # the stage's result reaches the printer

    @demo.command("other")
    def other() -> None:  # a second command, so "demo" is a subcommand
        pass

    r = CliRunner().invoke(demo, ["demo", "a.pt", "b.pt", "-o", "x", "--sizes", "8,16", "--cut", "-3.5", "-q",
                                  "--no-boot", "--do", "x=1", "--do", "y=-2"])
    assert r.exit_code == 0, r.output
    assert seen[-1] == Demo(["a.pt", "b.pt"], "x", (8, 16), -3.5, True, False, [("x", 1.0), ("y", -2.0)])
    assert CliRunner().invoke(demo, ["demo"]).exit_code == 0 and seen[-1] == Demo()
    bad = CliRunner().invoke(demo, ["demo", "--do", "x"])
    assert bad.exit_code == 2 and "NAME=VALUE" in bad.output


def test_ppo_statistics_are_columns_of_metrics_csv(ip_world, tmp_path):
    import csv

    out = tmp_path / "p.pt"
    proc = mood("--threads", 1, "train-policy", "--world", ip_world, "--algo", "ppo", "--episodes", 8,
                "--batch-episodes", 4, "--eval-every", 4, "--eval-episodes", 2, "--max-steps", 20, "--ppo-epochs", 3,
                "--device", "cpu", "-q", "-o", out)
    assert proc.returncode == 0, proc.stderr
    with open(tmp_path / "p" / "metrics.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    ppo = ["policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction", "explained_variance"]
    assert list(rows[0])[-len(ppo):] == ppo and len(rows) == 3
    assert all(rows[0][k] == "nan" for k in ppo)  # the evaluation before any update
    for r in rows[1:]:
        assert float(r["value_loss"]) > 0 and float(r["approx_kl"]) >= 0 and 0 <= float(r["clip_fraction"]) <= 1
        assert abs(float(r["entropy"]) - (0.5 * (1 + np.log(2 * np.pi)) - 0.5)) < 0.05  # log_std starts at -0.5
    import yaml
    assert yaml.safe_load((tmp_path / "p" / "config.yaml").read_text())["algo_config"]["epochs"] == 3


def test_tensorboard_writes_the_metrics_as_event_files(ip_world, tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "p.pt"
    proc = mood("--threads", 1, "train-policy", "--world", ip_world, "--algo", "reinforce", "--episodes", 4,
                "--batch-episodes", 2, "--eval-every", 2, "--eval-episodes", 2, "--max-steps", 20, "--tensorboard",
                "--device", "cpu", "-q", "-o", out)
    assert proc.returncode == 0, proc.stderr
    acc = EventAccumulator(str(tmp_path / "p")).Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"real_return", "loss", "return_mean", "return_std", "model_return"} <= tags
    assert [e.step for e in acc.Scalars("loss")] == [2, 4]  # NaN before the first update is not a scalar
    assert [e.step for e in acc.Scalars("real_return")] == [0, 2, 4]


def test_tensorboard_without_the_package_is_one_error_line(ip_world, tmp_path):
    out = tmp_path / "p.pt"
    blocker = tmp_path / "block"
    blocker.mkdir()
    (blocker / "tensorboard.py").write_text("raise ImportError('no tensorboard here')\n")
    env = {**__import__("os").environ, "PYTHONPATH": str(blocker)}
    proc = subprocess.run([sys.executable, "-m", "mood_cli", "train-policy", "--world", str(ip_world), "--episodes",
                           "2", "--tensorboard", "-o", str(out)], capture_output=True, text=True, env=env, timeout=300)
    assert_clean_error(proc, "--tensorboard needs the tensorboard package", out=out)


def test_version_and_the_versions_record():
    """`mood --version` prints the package version without importing torch; with -v, the record provenance writes."""
    from mood_cli import __version__

    proc = subprocess.run([sys.executable, "-X", "importtime", "-m", "mood_cli", "--version"], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.strip() == f"mood {__version__}", proc.stdout
    assert not re.search(r"\|\s+torch$", proc.stderr, re.M), "mood --version imported torch"
    proc = mood("--version", "-v")
    assert proc.returncode == 0, proc.stderr
    lines = dict(ln.split(": ", 1) for ln in proc.stdout.splitlines()[1:])
    from mood_cli.core.artifacts import versions

    assert set(lines) == set(versions()) and lines["mood"] == __version__ and lines["numba"] != "none"
