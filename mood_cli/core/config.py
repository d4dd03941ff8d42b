"""Config dataclasses as the one source of a stage's options: name, type, default and help in one field.

A stage's config declares each option once::

    epochs: int = field(default=2000, metadata={"help": "Passes over the data (paper: 2000)."})

and the ``mood`` command line is built from those fields (:mod:`mood_cli.cli.options`). The metadata
keys that mean something here are ``help`` (the option's help text), ``flags`` (its names, e.g.
``("-o", "--output")``), ``only`` (the values of another field it applies to, e.g.
``{"algo": ("ppo",)}``) and ``sets`` (the agent-config field a train-policy option overrides);
:mod:`mood_cli.cli.options` documents the rest. This module imports no torch, so the CLI can read
every config without importing the heavy layers.

>>> from dataclasses import dataclass, field
>>> @dataclass
... class Demo:
...     kind: str = "flow"
...     penalty: float = field(default=1.0, metadata={"help": "h", "only": {"kind": ("mopo",)}})
>>> check_applicable(Demo(kind="mopo", penalty=2.0))
>>> check_applicable(Demo(penalty=2.0))
Traceback (most recent call last):
...
mood_cli.core.errors.MoodError: --penalty applies to --kind mopo only: drop it, or use --kind mopo
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import MISSING, Field, fields
from pathlib import Path
from typing import Any

from mood_cli.core.errors import MoodError

__all__ = ["flag", "default_of", "check_applicable", "overrides", "NO_DEFAULT", "PARSERS", "parse_ints", "parse_sizes",
           "format_sizes", "parse_label_path", "parse_assignment", "parse_seeds"]

#: What :func:`default_of` returns for a field without a default (a required option).
NO_DEFAULT: Any = MISSING


def flag(f: Field) -> str:
    """The long flag of a config field: the first ``--name`` of its ``flags`` metadata (the part before a
    ``/`` of an on/off pair), else ``--`` and the field name with dashes.

    >>> from dataclasses import dataclass, field, fields
    >>> @dataclass
    ... class D:
    ...     batch_size: int = 1
    ...     json: str = field(default="", metadata={"flags": ("--json",)})
    >>> [flag(f) for f in fields(D)]
    ['--batch-size', '--json']
    """
    for name in f.metadata.get("flags", ()):
        if name.startswith("--"):
            return name.split("/")[0]
    return "--" + f.name.replace("_", "-")


def default_of(f: Field) -> Any:
    """A field's default value (its factory's value for a ``default_factory``), or :data:`NO_DEFAULT`."""
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    return NO_DEFAULT


def check_applicable(cfg: Any) -> None:
    """Refuse an option set (away from its default) where it does not apply.

    A field with ``"only": {"algo": ("ppo",)}`` in its metadata applies only while ``cfg.algo`` is
    ``ppo``; set with another algorithm it is a :class:`MoodError` naming the flag, never silently dropped.
    """
    names = {f.name: f for f in fields(cfg)}
    for f in fields(cfg):
        only = f.metadata.get("only")
        if not only or getattr(cfg, f.name) == default_of(f):
            continue
        for key, allowed in only.items():
            if getattr(cfg, key) not in allowed:
                choice = " or ".join(f"{flag(names[key])} {a}" for a in allowed)
                raise MoodError(f"{flag(f)} applies to {choice} only: drop it, or use {choice}")


def overrides(cfg: Any) -> dict[str, Any]:
    """The agent-config fields a stage config sets: ``{metadata["sets"]: value}`` for every field given (not None)."""
    return {f.metadata["sets"]: getattr(cfg, f.name) for f in fields(cfg)
            if "sets" in f.metadata and getattr(cfg, f.name) is not None}


def parse_ints(text: str, what: str = "values", example: str = "1,5,10", low: int = 1) -> tuple[int, ...]:
    """Comma-separated integers of at least ``low``: ``"1,5,10"`` -> ``(1, 5, 10)``; ``what`` names them in errors.

    >>> parse_ints("1,5,10")
    (1, 5, 10)
    """
    try:
        values = tuple(int(t) for t in text.split(","))
    except ValueError:
        raise MoodError(f"{what} '{text}' must be comma-separated integers, e.g. {example}") from None
    if not values or min(values) < low:
        raise MoodError(f"{what} '{text}' must be " + ("positive" if low == 1 else f"at least {low}"))
    return values


def parse_seeds(text: str) -> tuple[int, ...]:
    """Comma-separated distinct seeds, 0 or more: ``"0,1,2"`` -> ``(0, 1, 2)``.

    >>> parse_seeds("0,1,2")
    (0, 1, 2)
    """
    values = parse_ints(text, "seeds", "0,1,2", low=0)
    if len(set(values)) < len(values):
        raise MoodError(f"seeds '{text}' must be distinct")
    return values


def parse_sizes(text: str) -> tuple[int, ...]:
    """Comma-separated layer sizes: ``"64,64,64"`` -> ``(64, 64, 64)``."""
    return parse_ints(text, "layer sizes", "64,64,64")


def format_sizes(sizes: tuple[int, ...]) -> str:
    """The inverse of :func:`parse_sizes`: ``(64, 64)`` -> ``"64,64"``."""
    return ",".join(map(str, sizes))


def parse_label_path(spec: str) -> tuple[str, str]:
    """``LABEL=PATH`` -> (label, path); a bare ``PATH`` is labelled with its file stem.

    >>> parse_label_path("CNF=runs/grid/world.pt"), parse_label_path("runs/grid/mlp.pt")
    (('CNF', 'runs/grid/world.pt'), ('mlp', 'runs/grid/mlp.pt'))
    """
    label, sep, path = spec.partition("=")
    if not sep:
        return Path(spec).stem, spec
    if not label or not path:
        raise MoodError(f"'{spec}' must be LABEL=PATH (e.g. CNF=runs/grid/world.pt) or a bare PATH")
    return label, path


def parse_assignment(spec: str) -> tuple[str, float]:
    """``NAME=VALUE`` with a number VALUE -> (name, value), e.g. for ``--do pole_angle=0.1``.

    >>> parse_assignment("pole_angle=0.1")
    ('pole_angle', 0.1)
    """
    name, sep, value = spec.partition("=")
    try:
        if not sep or not name:
            raise ValueError
        return name, float(value)
    except ValueError:
        raise MoodError(f"'{spec}' must be NAME=VALUE with a number VALUE, e.g. pole_angle=0.1") from None


#: ``metadata["parse"]`` names: the parser of one command-line string and, where a default must be
#: shown as text, its inverse (None: the default is shown as it is).
PARSERS: dict[str, tuple[Callable[[str], Any], Callable[[Any], str] | None]] = {
    "sizes": (parse_sizes, format_sizes),
    "ints": (parse_ints, format_sizes),
    "seeds": (parse_seeds, format_sizes),
    "label_path": (parse_label_path, None),
    "assignment": (parse_assignment, None),
}
