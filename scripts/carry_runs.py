"""Carry an unfinished experiment to another machine: its checkpoints and run folders, not its data.

``pack`` copies every file of the chosen envs' folders in an experiment root (checkpoints, the
``resume.pt`` of stages that were stopped, their logs) except the HDF5 data sets and their run folders,
which ``mood collect`` and ``mood split`` write byte for byte the same from the same command and seed
(the logs but for their timings), and records each data set's SHA-256 in ``datasets.json``. The pack
replaces the destination folder whole.

``unpack`` checks that the regenerated data sets have those hashes, then copies the rest back, all with
one modification time later than the data's: make then counts every finished stage as up to date, and
each stopped one continues from its ``resume.pt`` (the Makefile passes ``--resume``) to the result it
would have reached without the stop. It refuses, before writing anything, when a data set is missing or
differs, or when a file it would write already exists with other bytes.

    python scripts/carry_runs.py pack runs/paper results/paper-pack Hopper
    python scripts/carry_runs.py unpack results/paper-pack runs/paper   # after regenerating the data

(``make -f examples/Makefile ENVS=Hopper pack`` and ``... unpack``, which regenerates the data first.)
"""

from __future__ import annotations

import filecmp
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import yaml

from mood_cli.core.artifacts import copy_file, sha256_file
from mood_cli.core.errors import exit_code
from mood_cli.core.runs import run_dir_for

__all__ = ["pack", "unpack", "DATASETS"]

DATASETS = "datasets.json"


def _files(folder: Path) -> list[Path]:
    """Every file under ``folder`` but temporary files of writes in progress, sorted."""
    return sorted(p for p in folder.rglob("*") if p.is_file() and not (p.name.startswith(".") and
                                                                       p.name.endswith(".tmp")))


def pack(root: str | Path, dest: str | Path, envs: list[str] | None = None) -> int:
    """Copy ``root/ENV`` for each env (default: every folder) without data sets; returns files copied."""
    root, dest = Path(root), Path(dest)
    if not root.is_dir():
        raise ValueError(f"{root} is not a folder: pass the experiment root (e.g. runs/paper)")
    if dest.resolve().is_relative_to(root.resolve()):
        raise ValueError(f"{dest} is inside {root}: pack to a folder outside the experiment")
    envs = envs or sorted(p.name for p in root.iterdir() if p.is_dir())
    missing = [e for e in envs if not (root / e).is_dir()]
    if missing:
        raise ValueError(f"{root} has no folder {', '.join(missing)}: name envs the experiment has run")
    files = [f for e in envs for f in _files(root / e)]
    data = [f for f in files if f.suffix == ".h5"]
    datasets = {f.relative_to(root).as_posix(): sha256_file(f) for f in data}
    logs = {run_dir_for(f) for f in data}
    files = [f for f in files if f.suffix != ".h5" and not logs.intersection(f.parents)]
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent))
    try:
        for f in files:
            copy_file(f, tmp / f.relative_to(root))
        (tmp / DATASETS).write_text(json.dumps(datasets, indent=1) + "\n")
        old = dest.with_name(tmp.name + ".old")
        if dest.exists():
            dest.rename(old)
        tmp.rename(dest)
        shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return len(files)


def unpack(packed: str | Path, root: str | Path) -> int:
    """Copy a pack back into ``root``, whose data sets must be the packed ones; returns files copied."""
    packed, root = Path(packed), Path(root)
    try:
        datasets = json.loads((packed / DATASETS).read_text())
    except (OSError, ValueError):
        raise ValueError(f"{packed} has no readable {DATASETS}: pass a folder written by "
                         "`carry_runs.py pack`") from None
    for rel, digest in datasets.items():
        if not (root / rel).is_file():
            raise ValueError(f"{root / rel} is missing: regenerate the data sets first "
                             "(`make -f examples/Makefile unpack` does)")
        if sha256_file(root / rel) != digest:
            raise ValueError(f"{root / rel} differs from the data set the packed checkpoints were fitted on: "
                             "regenerate it with the same mood version, command and seed")
    target = {f: root / f.relative_to(packed) for f in _files(packed) if f != packed / DATASETS}
    for f, t in target.items():  # a stage resumes only with the output path it was started with
        out = f.name == "config.yaml" and _output(f)
        if out and run_dir_for(out).resolve() != t.parent.resolve():
            raise ValueError(f"the packed stage {f.parent.relative_to(packed)} wrote {out}, not under {root}: "
                             "unpack into the experiment root it ran in, from the same folder")
    clash = [t for f, t in target.items() if t.is_file() and not filecmp.cmp(f, t, shallow=False)]
    if clash:
        raise ValueError(f"{clash[0]} exists with other bytes than the pack's ({len(clash)} such files): "
                         "unpack into a fresh experiment folder, or delete them")
    # one time, later than every data set's, so that make rebuilds nothing that was packed
    when = max([time.time()] + [(root / rel).stat().st_mtime + 1 for rel in datasets])
    for f, t in target.items():
        os.utime(copy_file(f, t), (when, when))
    return len(target)


def _output(config: Path) -> str | None:
    """The ``output`` a run folder's config.yaml names."""
    try:
        cfg = yaml.safe_load(config.read_text())
    except yaml.YAMLError:
        raise ValueError(f"{config} is not readable YAML: pack the experiment again") from None
    return cfg.get("output") if isinstance(cfg, dict) else None


def main(argv: list[str]) -> int:
    usage = ("usage: python scripts/carry_runs.py pack EXPERIMENT_ROOT PACK [ENV ...]\n"
             "       python scripts/carry_runs.py unpack PACK EXPERIMENT_ROOT")
    if len(argv) < 3 or argv[0] not in ("pack", "unpack") or (argv[0] == "unpack" and len(argv) != 3):
        print(usage, file=sys.stderr)
        return 2
    work = (lambda: pack(argv[1], argv[2], argv[3:])) if argv[0] == "pack" else (lambda: unpack(argv[1], argv[2]))
    return exit_code(lambda: print(f"{argv[0]}ed {work()} files from {argv[1]} into {argv[2]}"))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
