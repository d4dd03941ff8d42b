"""scripts/carry_runs.py: an experiment stopped on one machine continues on another to the same result."""

import importlib.util
import json
import shutil
import subprocess

import pytest
import torch

from .conftest import IP_GRAPH, ROOT
from .test_resume import kill_after_checkpoint, metrics, mood_cmd

spec = importlib.util.spec_from_file_location("carry_runs", ROOT / "scripts" / "carry_runs.py")
carry_runs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(carry_runs)

FIT = ["fit-flow", "exp/IP/data.h5", "--graph", IP_GRAPH, "--epochs", 150, "--hidden", "16,16",
       "--checkpoint-every", 10, "-q"]


def files(folder):
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file())


def test_pack_then_unpack_continues_a_stopped_fit_to_the_uninterrupted_result(ip_data, tmp_path, capsys,
                                                                              monkeypatch):
    a, b = tmp_path / "a", tmp_path / "b"  # two machines' clones: the same relative paths
    for clone in (a, b):
        (clone / "exp" / "IP").mkdir(parents=True)
        shutil.copyfile(ip_data, clone / "exp" / "IP" / "data.h5")
    subprocess.run(mood_cmd(*FIT, "-o", "exp/IP/done.pt"), cwd=a, check=True, capture_output=True)
    (a / "exp" / "IP" / ".done.pt.x.tmp").write_text("a write in progress")
    assert kill_after_checkpoint([*FIT, "-o", "exp/IP/cut.pt"], a / "exp" / "IP" / "cut", cwd=a)
    stopped = files(a / "exp")

    assert carry_runs.main(["pack", str(a / "exp"), str(tmp_path / "pk"), "IP"]) == 0
    packed = files(tmp_path / "pk")
    assert packed == sorted(["datasets.json", *(f for f in stopped if not f.endswith((".h5", ".tmp")))])
    assert "IP/cut/resume.pt" in packed and not any(f.endswith(".h5") or f.endswith(".tmp") for f in packed)
    assert "IP/data.h5" in json.loads((tmp_path / "pk" / "datasets.json").read_text())

    assert carry_runs.main(["unpack", str(tmp_path / "pk"), str(b / "exp")]) == 2  # run from elsewhere
    assert "wrote exp/IP/cut.pt, not under" in capsys.readouterr().err
    monkeypatch.chdir(b)  # as make does: from the clone's root, where the stages ran
    assert carry_runs.main(["unpack", str(tmp_path / "pk"), "exp"]) == 0
    assert "unpacked" in capsys.readouterr().out
    data_time = (b / "exp" / "IP" / "data.h5").stat().st_mtime
    assert all((b / "exp" / f).stat().st_mtime > data_time for f in packed if f != "datasets.json")
    assert carry_runs.main(["unpack", str(tmp_path / "pk"), "exp"]) == 0  # the same bytes: no clash

    # machine b finishes the stopped fit; it ends as the uninterrupted fit on machine a
    subprocess.run(mood_cmd(*FIT, "-o", "exp/IP/cut.pt", "--resume"), cwd=b, check=True, capture_output=True)
    done, cut = (torch.load(p, weights_only=True)["flow_state"] for p in (a / "exp/IP/done.pt", b / "exp/IP/cut.pt"))
    assert all(torch.equal(done[k], cut[k]) for k in done)
    assert metrics(a / "exp/IP/done/metrics.csv") == metrics(b / "exp/IP/cut/metrics.csv")


@pytest.mark.parametrize("damage, message", [
    ("no-data", "is missing: regenerate the data sets first"),
    ("other-data", "differs from the data set the packed checkpoints were fitted on"),
    ("clash", "exists with other bytes than the pack's"),
])
def test_unpack_refuses_missing_or_other_data_and_clashes_before_writing(ip_data, tmp_path, capsys, damage,
                                                                        message):
    src, dest = tmp_path / "src", tmp_path / "dest"
    (src / "IP" / "models" / "flow").mkdir(parents=True)
    shutil.copyfile(ip_data, src / "IP" / "data.h5")
    (src / "IP" / "models" / "flow" / "log.txt").write_text("fitted\n")
    (src / "IP" / "models" / "flow.pt").write_bytes(b"weights")
    assert carry_runs.main(["pack", str(src), str(tmp_path / "pk")]) == 0
    (dest / "IP" / "models" / "flow").mkdir(parents=True)
    if damage != "no-data":
        shutil.copyfile(ip_data, dest / "IP" / "data.h5")
    if damage == "other-data":
        with open(dest / "IP" / "data.h5", "ab") as f:
            f.write(b"\0")
    if damage == "clash":
        (dest / "IP" / "models" / "flow" / "log.txt").write_text("another run\n")
    before = files(dest)
    assert carry_runs.main(["unpack", str(tmp_path / "pk"), str(dest)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and message in err and len(err.splitlines()) == 1
    assert files(dest) == before and not (dest / "IP" / "models" / "flow.pt").exists()


def test_pack_replaces_an_old_pack_and_refuses_bad_arguments(tmp_path, capsys):
    (tmp_path / "exp" / "IP" / "run").mkdir(parents=True)
    (tmp_path / "exp" / "IP" / "run" / "resume.pt").write_bytes(b"state")
    assert carry_runs.main(["pack", str(tmp_path / "exp"), str(tmp_path / "pk")]) == 0
    (tmp_path / "exp" / "IP" / "run" / "resume.pt").unlink()  # the stage finished since
    (tmp_path / "exp" / "IP" / "run.pt").write_bytes(b"weights")
    assert carry_runs.main(["pack", str(tmp_path / "exp"), str(tmp_path / "pk")]) == 0
    assert files(tmp_path / "pk") == ["IP/run.pt", "datasets.json"]
    assert {p.name for p in tmp_path.iterdir()} == {"exp", "pk"}  # no temporary or old pack left
    capsys.readouterr()
    for argv, message in [(["pack", str(tmp_path / "nowhere"), str(tmp_path / "x")], "is not a folder"),
                          (["pack", str(tmp_path / "exp"), str(tmp_path / "exp" / "in")], "is inside"),
                          (["pack", str(tmp_path / "exp"), str(tmp_path / "x"), "Hopper"], "has no folder Hopper"),
                          (["unpack", str(tmp_path / "exp"), str(tmp_path / "y")], "has no readable datasets.json"),
                          (["unpack", str(tmp_path / "pk")], "usage:")]:
        assert carry_runs.main(argv) == 2
        assert message in capsys.readouterr().err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
