"""Resumable runs: a training stage saves ``resume.pt`` in its run folder every so often, and
the same command with ``--resume`` continues from it.

The file is a weights-only checkpoint holding the stage's model and optimiser states, the
RNG states and how many metric rows had been written, so that the resumed run ends with the
same result as one that was never interrupted (on the CPU, same seed and thread count).
A resume file whose config differs from the command's is refused.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from mood_cli.core.artifacts import atomic_write
from mood_cli.core.errors import MoodError

__all__ = ["RESUME_FILE", "save_resume", "load_resume", "resume_key", "clear_resume"]

RESUME_FILE = "resume.pt"
#: What may differ between a run and its resume: verbosity, device, checkpointing, where scalars are also
#: written, and ``no_graph`` (implied by ``graph`` being None).
_IGNORED = {"quiet", "resume", "device", "checkpoint_every", "tensorboard", "no_graph"}


def resume_key(config: dict[str, Any]) -> dict[str, Any]:
    """The part of a config that must match for a resume (not the verbosity or the device).

    Options left unset (None: the stage's default) are left out, so a resume file written
    before an option existed still matches a command that does not use it."""
    return {k: str(v) for k, v in config.items() if k not in _IGNORED and v is not None}


def save_resume(run_dir: Path, config: dict[str, Any], state: dict[str, Any]) -> None:
    with atomic_write(Path(run_dir) / RESUME_FILE) as tmp:
        torch.save({"format": "mood", "kind": "resume", "key": resume_key(config), **state}, tmp)


def load_resume(run_dir: Path, config: dict[str, Any]) -> dict[str, Any] | None:
    """The saved state, or None when there is nothing to resume."""
    path = Path(run_dir) / RESUME_FILE
    if not path.is_file():
        return None
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001
        raise MoodError(f"{path} is damaged: delete it and rerun without --resume") from None
    saved = {k: v for k, v in (blob.get("key") or {}).items()  # older files kept unset ones
             if v != "None" and k not in _IGNORED}
    if saved != resume_key(config):
        raise MoodError(f"{path} was written by a run with other options: rerun with the same options, "
                        "or without --resume to start over")
    return blob


def clear_resume(run_dir: Path) -> None:
    (Path(run_dir) / RESUME_FILE).unlink(missing_ok=True)
