"""The scaffold every training stage runs in: its run folder, its resume state, its metrics, its finish.

A stage builds a :class:`StageRun` from its output path and config, reads ``run.state`` (the saved
resume state, or None) to restore what it trains, opens the folder, writes rows as it goes, saves
its state every so often, and finishes::

    run = StageRun(out, asdict(cfg), resume=cfg.resume)        # loads runs/x/flow/resume.pt if asked
    if run.state is not None:
        model.load_state_dict(run.state["model"])
    run.open()                                                 # config.yaml, metrics.csv, log.txt
    with run.progress("fit-flow", cfg.epochs) as bar:
        fit(..., checkpoint=run.fit_checkpoint(lambda: {"model": model.state_dict()}),
            restore=run.fit_state)                             # resume.pt every N epochs
    save_checkpoint(out, "flow", blob)
    run.finish(result)                                         # result.json; resume.pt removed

A resumed run keeps the metric rows its checkpoint had written (``rows``) and continues the clock,
so it ends with the same files as an uninterrupted run. With ``tensorboard`` every numeric
metric is also written as a TensorBoard scalar in the run folder.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, is_dataclass
from pathlib import Path
from typing import Any

from mood_cli.core.errors import MoodError
from mood_cli.core.resume import clear_resume, load_resume, save_resume
from mood_cli.core.runs import RunDir, progress, run_dir_for

__all__ = ["StageRun", "summary_writer"]


def summary_writer(path: Path) -> Any:
    """A ``torch.utils.tensorboard.SummaryWriter`` writing into ``path`` (imported only when asked for)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        raise MoodError("--tensorboard needs the tensorboard package: pip install tensorboard (the package's "
                        "optional 'tensorboard' extra), or drop --tensorboard") from None
    return SummaryWriter(log_dir=str(path))


class StageRun:
    """One training stage's run folder (``-o runs/ip/flow.pt`` -> ``runs/ip/flow/``), from resume to finish."""

    def __init__(self, output: str | Path, config: dict[str, Any], resume: bool = False,
                 quiet: bool = False) -> None:
        self.path = run_dir_for(output)
        self.config, self.quiet = config, quiet
        self.state: dict[str, Any] | None = load_resume(self.path, config) if resume else None
        self.dir: RunDir | None = None
        self._writer: Any = None

    @property
    def fit_state(self) -> dict[str, Any] | None:
        """The fit loop's saved state (``state["fit"]``), or None for a fresh run."""
        return self.state["fit"] if self.state is not None else None

    @property
    def epochs_done(self) -> int:
        return int(self.state["fit"]["epoch"]) if self.state is not None else 0

    def open(self, record: dict[str, Any] | None = None, resumed: str | None = None,
             tensorboard: bool = False) -> RunDir:
        """Write ``config.yaml`` (the config and ``record``) and open the metrics and the log.

        The log's first line is ``started``, or ``resumed`` (default: ``resumed after epoch N``).
        """
        if tensorboard:
            self._writer = summary_writer(self.path)
        rows = self.state["rows"] if self.state is not None else None
        self.dir = RunDir(self.path, {**self.config, **(record or {})}, resume_rows=rows)
        if self.state is None:
            self.log("started")
        else:
            self.log(resumed or f"resumed after epoch {self.epochs_done}")
        return self.dir

    def _open_dir(self) -> RunDir:
        if self.dir is None:
            raise RuntimeError("StageRun.open() must come before writing to the run folder")
        return self.dir

    @property
    def rows(self) -> int:
        return self._open_dir().rows

    def log(self, message: str) -> None:
        self._open_dir().log(message)

    def metric(self, row: dict[str, Any], step: str = "epoch") -> None:
        """One ``metrics.csv`` row (and, with TensorBoard, each finite number as a scalar at ``row[step]``)."""
        self._open_dir().metric(row)
        if self._writer is not None:
            for key, value in row.items():
                if key != step and isinstance(value, int | float) and math.isfinite(value):
                    self._writer.add_scalar(key, value, int(row[step]))
            self._writer.flush()

    def save(self, state: dict[str, Any]) -> None:
        """Write ``resume.pt``: ``state`` and how many metric rows the run has written."""
        save_resume(self.path, self.config, {**state, "rows": self.rows})

    def fit_checkpoint(self, extra: Callable[[], dict[str, Any]] = dict) -> Callable[..., None]:
        """The checkpoint callback of a fit loop: saves ``{"fit": loop state, **extra()}``."""
        def checkpoint(*args: Any) -> None:
            self.save({"fit": args[-1], **extra()})
        return checkpoint

    @contextmanager
    def progress(self, description: str, total: int, done: int | None = None) -> Iterator[Any]:
        """The stage's progress bar, starting at ``done`` (default: the epochs a resumed fit had done)."""
        with progress(description, total, self.quiet, self.epochs_done if done is None else done) as bar:
            yield bar

    def finish(self, result: Any) -> None:
        """Remove ``resume.pt`` and write ``result.json`` (a dataclass or a dict); close the folder."""
        clear_resume(self.path)
        res = asdict(result) if is_dataclass(result) else dict(result)
        if self._writer is not None:
            self._writer.close()
        self._open_dir().finish({k: str(v) if isinstance(v, Path) else v for k, v in res.items()})
