"""Reading a user's YAML file safely: no tags, no code, and one error line for a file that is not YAML."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from mood_cli.core.errors import MoodError

__all__ = ["read_yaml"]


def read_yaml(path: Path, what: str, loader: type[yaml.SafeLoader] = yaml.SafeLoader) -> Any:
    """The parsed contents of ``path`` (a ``what``: "graph", "env spec"), read with a safe loader.

    Syntax errors and non-text files become a :class:`MoodError` naming the line to fix.
    """
    try:
        return yaml.load(path.read_text(), Loader=loader)  # noqa: S506 - loader is SafeLoader or a subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark is not None else ""
        raise MoodError(f"{what} {path} is not valid YAML{where}: fix the syntax") from None
    except UnicodeDecodeError:
        raise MoodError(f"{what} {path} is not a text file: pass a YAML {what}") from None
