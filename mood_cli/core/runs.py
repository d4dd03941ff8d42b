"""Run folders: every training stage writes ``config.yaml``, ``metrics.csv``, ``log.txt`` and
``result.json`` into a folder named after its output (``-o runs/ip/flow.pt`` -> ``runs/ip/flow/``).
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from mood_cli.core.artifacts import atomic_write

__all__ = ["RunDir", "run_dir_for", "progress", "progress_bars", "console"]

console = Console(stderr=True, soft_wrap=True)


def run_dir_for(output: str | Path) -> Path:
    """The run folder of an output file: its path without the suffix."""
    output = Path(output)
    return output.with_suffix("") if output.suffix else output.with_name(output.name + "_run")


def _last_wall_s(lines: list[str]) -> float:
    """The ``wall_s`` of the last row of a metrics CSV's lines (0 when there is none)."""
    rows = list(csv.DictReader(lines))
    try:
        return float(rows[-1]["wall_s"]) if rows else 0.0
    except (KeyError, TypeError, ValueError):
        return 0.0


class RunDir:
    """A run folder with an append-only metrics CSV (flushed per row, so a killed run keeps its log).

    A resumed run's clock continues from the last kept row's ``wall_s``, so ``wall_s`` in
    ``metrics.csv``, ``log.txt`` and ``result.json`` adds up the run's segments, about what an
    uninterrupted run takes (the killed segment's work after its last checkpoint is redone, and
    counted once).
    """

    def __init__(self, path: str | Path, config: dict[str, Any], resume_rows: int | None = None) -> None:
        """``resume_rows``: continue a killed run whose checkpoint had written that many metric rows."""
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=True)
        self.start = time.time()
        with atomic_write(self.path / "config.yaml") as tmp:
            tmp.write_text(yaml.safe_dump(json.loads(json.dumps(config, default=str)), sort_keys=False))
        metrics = self.path / "metrics.csv"
        self.rows = 0
        if resume_rows is not None and metrics.is_file():
            kept = metrics.read_text().splitlines(keepends=True)[:resume_rows + 1]
            with atomic_write(metrics) as tmp:
                tmp.write_text("".join(kept))
            self.rows = max(len(kept) - 1, 0)
            self.start -= _last_wall_s(kept)
        mode = "a" if resume_rows is not None else "w"
        self._metrics = open(metrics, mode, newline="")  # noqa: SIM115
        self._writer: csv.DictWriter | None = None
        self._log = open(self.path / "log.txt", mode)  # noqa: SIM115

    def log(self, msg: str) -> None:
        self._log.write(f"[{time.time() - self.start:9.1f}s] {msg}\n")
        self._log.flush()

    def metric(self, row: dict[str, Any]) -> None:
        row = {"wall_s": round(time.time() - self.start, 3), **row}
        if self._writer is None:
            self._writer = csv.DictWriter(self._metrics, fieldnames=list(row))
            if self._metrics.tell() == 0:
                self._writer.writeheader()
        self._writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in row.items()})
        self._metrics.flush()
        self.rows += 1

    def finish(self, result: dict[str, Any]) -> None:
        result = {"wall_s": round(time.time() - self.start, 3), **result}
        with atomic_write(self.path / "result.json") as tmp:
            tmp.write_text(json.dumps(result, indent=2, default=str))
        self.close()

    def close(self) -> None:
        self._metrics.close()
        self._log.close()


class _Bar:
    """One task of a rich progress display; ``advance(n, info)`` moves it and shows a short status text."""

    def __init__(self, prog: Progress, task: Any) -> None:
        self.prog, self.task = prog, task

    def advance(self, n: int = 1, info: str | None = None) -> None:
        self.prog.update(self.task, advance=n, **({"info": info} if info is not None else {}))


@contextmanager
def progress_bars(tasks: Sequence[tuple[str, int, int]], quiet: bool = False) -> Iterator[list[_Bar]]:
    """One rich progress bar per ``(description, total, completed)``, shown together."""
    cols = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(), TimeRemainingColumn()]
    with Progress(*cols, console=console, disable=quiet, transient=False) as prog:
        yield [_Bar(prog, prog.add_task(d, total=total, info="", completed=done)) for d, total, done in tasks]


@contextmanager
def progress(description: str, total: int, quiet: bool = False, completed: int = 0) -> Iterator[Any]:
    """A rich progress bar; ``bar.advance(n, info)`` moves it and shows a short status text."""
    with progress_bars([(description, total, completed)], quiet) as bars:
        yield bars[0]
