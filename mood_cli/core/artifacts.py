"""On-disk artifacts: atomic writes, content hashes, provenance and safe checkpoints.

Every file `mood` writes goes through :func:`atomic_write`: it is written to a
temporary file next to its target and renamed over it only once complete, so a
crash or a bad input never leaves a partial file behind.

Checkpoints are plain dictionaries of tensors, numbers, strings, lists and dicts,
loaded with ``torch.load(weights_only=True)``: a crafted file cannot run code.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import platform
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mood_cli._version import __version__
from mood_cli.core.errors import MoodError

__all__ = [
    "FORMAT",
    "atomic_write",
    "copy_file",
    "write_csv",
    "sha256_file",
    "cpu_name",
    "versions",
    "provenance",
    "save_checkpoint",
    "load_checkpoint",
    "check_output_path",
    "check_output_dir",
]

FORMAT = "mood"


@contextlib.contextmanager
def atomic_write(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; rename it onto ``path`` on success.

    On any exception the temporary file is removed and the target is untouched. The file
    gets the permissions a plain ``open(path, "w")`` would give (0o666 less the umask),
    not the owner-only 0o600 of the temporary file, so shared data sets stay readable.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, path)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def copy_file(src: str | Path, dest: str | Path) -> Path:
    """Copy a file's bytes to ``dest`` atomically (making its folders); returns ``dest``."""
    with atomic_write(dest) as tmp:
        shutil.copyfile(src, tmp)
    return Path(dest)


def _umask() -> int:
    """The process's umask (read by setting it and putting it back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def write_csv(path: str | Path, rows: list[dict[str, Any]]) -> None:
    """``rows`` (dicts with the same keys, in order) as a CSV file with a header, written atomically."""
    with atomic_write(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (the identity later stages check).

    A folder (a Minari data set) hashes as the sequence of its files' relative paths and
    bytes, in sorted order, so any change to any file in it changes the hash.
    """
    path = Path(path)
    folder = path.is_dir()
    h = hashlib.sha256()
    for file in sorted(p for p in path.rglob("*") if p.is_file()) if folder else [path]:
        if folder:
            h.update(file.relative_to(path).as_posix().encode() + b"\0")
        with open(file, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def cpu_name() -> str:
    """The CPU's model name (Linux's ``/proc/cpuinfo``; elsewhere what :mod:`platform` reports)."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def _dist_version(name: str) -> str:
    """An installed distribution's version without importing it, or ``none``."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "none"


def versions() -> dict[str, str]:
    """Versions of everything that can change a result, the CPU it ran on and torch's thread count.

    The same seed and releases give the same bytes on the same kind of CPU at the same thread count. Another
    CPU can give other last bits: torch picks its vectorised kernels by the CPU's instruction set
    (``cpu_capability``: AVX2, AVX512, ...), and a kernel of another vector width sums in another order.
    Another thread count can too: torch splits a matrix product's sums over its threads (``torch_threads``,
    the intra-op threads when the artifact was written; ``collect`` runs on one whatever ``--threads`` says).
    """
    import gymnasium
    import h5py
    import mujoco
    import numpy
    import torch  # imported here: `mood --help` must not pay for torch
    import zuko

    return {k: str(v) for k, v in {
        "mood": __version__,
        "python": platform.python_version(),
        "torch": torch.__version__,
        "zuko": zuko.__version__,
        "gymnasium": gymnasium.__version__,
        "mujoco": mujoco.__version__,
        "numpy": numpy.__version__,
        "h5py": h5py.__version__,
        "numba": _dist_version("numba"),  # the fused world step's kernels (mood_cli.models.steps)
        "cpu": cpu_name(),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "torch_threads": torch.get_num_threads(),
    }.items()}


def provenance(stage: str, config: dict[str, Any], inputs: dict[str, str | Path]) -> dict[str, Any]:
    """What produced an artifact: the stage, its config, its inputs' hashes, the versions."""
    return {
        "stage": stage,
        "config": json.loads(json.dumps(config, default=str)),
        "inputs": {name: {"path": str(p), "sha256": sha256_file(p)} for name, p in inputs.items()},
        "versions": versions(),
    }


def check_output_path(path: str | Path, inputs: list[str | Path] = ()) -> Path:
    """Refuse an output path that is a folder or that would overwrite an input."""
    path = Path(path)
    if path.is_dir():
        raise MoodError(f"output {path} is a folder: pass a file path with -o")
    for p in inputs:
        if Path(p).is_dir() and path.resolve().is_relative_to(Path(p).resolve()):
            raise MoodError(f"output {path} is inside the input folder {p}: choose another -o path")
        if Path(p).exists() and path.exists() and path.resolve() == Path(p).resolve():
            raise MoodError(f"output {path} is also an input: choose another -o path")
    return path


def check_output_dir(path: str | Path) -> Path:
    """Refuse an output folder path that is an existing file (a stage writing several files there)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise MoodError(f"output {path} is a file: pass a folder with -o")
    return path


def save_checkpoint(path: str | Path, kind: str, payload: dict[str, Any]) -> Path:
    """Write ``payload`` as a mood checkpoint of the given kind (flow, world, policy), atomically."""
    import torch  # imported here: `mood --help` must not pay for torch

    _check_finite(payload, kind)
    blob = {"format": FORMAT, "kind": kind, **payload}
    with atomic_write(path) as tmp:
        torch.save(blob, tmp)
    return Path(path)


def _check_finite(obj: Any, kind: str) -> None:
    import torch  # imported here: `mood --help` must not pay for torch

    if isinstance(obj, torch.Tensor):
        if obj.is_floating_point() and not torch.isfinite(obj).all():
            raise MoodError(f"refusing to write a {kind} checkpoint with NaN or inf weights: "
                            "training diverged; lower the learning rate or check the data for outliers")
    elif isinstance(obj, dict):
        for v in obj.values():
            _check_finite(v, kind)
    elif isinstance(obj, list | tuple):
        for v in obj:
            _check_finite(v, kind)


def load_checkpoint(path: str | Path, kind: str | tuple[str, ...]) -> dict[str, Any]:
    """Load a mood checkpoint safely and check that it is of the expected kind."""
    import torch  # imported here: `mood --help` must not pay for torch

    path = Path(path)
    kinds = (kind,) if isinstance(kind, str) else kind
    if not path.is_file():
        raise MoodError(f"checkpoint {path} does not exist: pass the file written by the earlier stage")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()] or [type(exc).__name__]
        why = next((ln for ln in lines if "Unsupported global" in ln), lines[0])
        why = why.split(" was not an allowed global")[0].replace("WeightsUnpickler error: ", "")
        raise MoodError(f"{path} is not a loadable mood checkpoint ({why[:100]}): it is corrupt, truncated, "
                        "or holds objects other than weights; refusing to run code from it") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise MoodError(f"{path} is not a mood checkpoint: pass a file written by `mood`")
    if blob.get("kind") not in kinds:
        want = " or ".join(kinds)
        raise MoodError(f"{path} is a {blob.get('kind')} checkpoint but a {want} checkpoint is needed "
                        f"here: pass the output of the matching stage")
    return blob
