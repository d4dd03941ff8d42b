"""Copy an experiment folder's logs, without its data sets and checkpoints, into a folder to keep.

For every finished stage (a folder with ``result.json``: policy runs, flows, worlds) the text files
``config.yaml``, ``metrics.csv``, ``result.json`` and ``log.txt`` are copied to the same relative path, and so
is every policy's real-env evaluation beside its checkpoint (``seedR.eval.json``, which the workflow's
``evaluations`` target writes with ``mood evaluate --json``); for every split ``ENV/{low,medium}.h5`` (or a
replicate's, ``ENV/rR/{low,medium}.h5``) its top-10% episode return goes to ``splits.json`` beside it (a split
the source lacks keeps the entry an earlier archive wrote).
``mood report --grid DEST`` then draws the same figure and table as on the source folder (it reads
``splits.json`` where the data sets are absent), so results measured on different machines or days
can be committed, merged and reported together. Unfinished stages are skipped; an existing
archive is updated in place (a file of the same name is replaced). ``--only GLOB`` (repeatable) keeps the
stages (and evaluations) whose folder, relative to the root, matches one of the globs (``fnmatch``: ``*``
crosses ``/``); the splits' tops are archived all the same.

    python scripts/archive_runs.py runs/paper results/paper
    python scripts/archive_runs.py runs/fast results/fast-offline --only "*/iql-*" --only "*/td3bc-*"
"""

from __future__ import annotations

import argparse
import json
import sys
from fnmatch import fnmatchcase
from pathlib import Path

from mood_cli.core.artifacts import atomic_write, copy_file
from mood_cli.core.errors import exit_code
from mood_cli.data.datasets import load_dataset
from mood_cli.stages.report import REPLICATE, read_json_object

__all__ = ["archive", "split_folders", "LOGS"]

LOGS = ("config.yaml", "metrics.csv", "result.json", "log.txt")


def split_folders(src: Path) -> list[Path]:
    """The folders that may hold splits: every env's (``ENV/``) and every replicate's (``ENV/rR/``)."""
    envs = sorted(p for p in src.iterdir() if p.is_dir())
    return [f for env in envs for f in (env, *sorted(r for r in env.iterdir() if r.is_dir()
                                                       and REPLICATE.fullmatch(r.name)))]


def archive(src: str | Path, dest: str | Path, only: list[str] | None = None) -> list[str]:
    """Copy finished stages' logs and the policies' evaluations (of the folders matching a glob of ``only``,
    when given) and the splits' top-10% returns; returns the copied stage folders and evaluation files."""
    src, dest = Path(src), Path(dest)
    if not src.is_dir():
        raise ValueError(f"{src} is not a folder: pass the experiment root (e.g. runs/paper)")
    if dest.resolve().is_relative_to(src.resolve()):
        raise ValueError(f"{dest} is inside {src}: archive to a folder outside the experiment")
    # read every split first: a damaged data set stops the archive before anything is written
    splits = {folder.relative_to(src).as_posix(): {
        q: {"top10_return": load_dataset(folder / f"{q}.h5").top_return(0.1)}
        for q in ("low", "medium") if (folder / f"{q}.h5").is_file()} for folder in split_folders(src)}
    for env, kept in splits.items():  # an earlier archive's entries stay unless this root measures them again
        earlier = dest / env / "splits.json"
        if kept and earlier.is_file():
            splits[env] = {**read_json_object(earlier, f"delete {earlier} and archive again"), **kept}

    def selected(folder: Path) -> bool:
        return not only or any(fnmatchcase(folder.relative_to(src).as_posix(), glob) for glob in only)

    copied = []
    for result in sorted(src.rglob("result.json")):
        if not selected(result.parent):
            continue
        folder = result.parent.relative_to(src)
        for name in LOGS:
            if (result.parent / name).is_file():
                copy_file(result.parent / name, dest / folder / name)
        copied.append(folder.as_posix())
    for evaluation in sorted(src.rglob("*.eval.json")):
        if selected(evaluation.parent):
            copy_file(evaluation, dest / evaluation.relative_to(src))
            copied.append(evaluation.relative_to(src).as_posix())
    for env, kept in splits.items():
        if kept:
            with atomic_write(dest / env / "splits.json") as tmp:
                tmp.write_text(json.dumps(kept, indent=1) + "\n")
    return copied


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="python scripts/archive_runs.py", description=__doc__.split("\n")[0])
    parser.add_argument("root", metavar="EXPERIMENT_ROOT")
    parser.add_argument("dest", metavar="ARCHIVE")
    parser.add_argument("--only", action="append", metavar="GLOB", help="archive only the stages matching GLOB")
    try:
        args = parser.parse_args(argv)
    except SystemExit as stop:  # argparse printed its usage and the error (or --help)
        return int(stop.code or 0)

    def run() -> None:
        copied = archive(args.root, args.dest, args.only)
        evaluations = sum(c.endswith(".eval.json") for c in copied)
        print(f"archived {len(copied) - evaluations} finished stages and {evaluations} evaluations "
              f"from {args.root} into {args.dest}")

    return exit_code(run)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
