"""The one exception type for bad input, and the one boundary that turns it into an error line.

Every command (the ``mood`` CLI and the scripts in ``scripts/``) runs its work through
:func:`guarded`: a bad input becomes one ``error:`` line on stderr naming the problem and the
fix, and exit code 2, with no traceback. Anything else is a bug and keeps its traceback.

Example:
    >>> guarded(lambda: 1 + 1)
    2
    >>> def load():
    ...     raise MoodError("data.h5 does not exist: pass the path `mood collect` wrote")
    >>> exit_code(load)  # after the line "error: data.h5 does not exist: ..." on stderr
    2
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import TypeVar

__all__ = ["MoodError", "guarded", "exit_code", "SCRIPT_ERRORS"]

T = TypeVar("T")


class MoodError(Exception):
    """A problem with the user's input: the message names the problem and the fix."""


#: What a script treats as bad input: its own checks raise ValueError, and a path it cannot read OSError.
SCRIPT_ERRORS: tuple[type[Exception], ...] = (MoodError, ValueError, OSError)


def guarded(work: Callable[[], T], catch: tuple[type[Exception], ...] = (MoodError,)) -> T:
    """Run ``work`` and return its value; a ``catch`` exception becomes one ``error:`` line and exit code 2."""
    try:
        return work()
    except catch as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        raise SystemExit(2) from None


def exit_code(work: Callable[[], object], catch: tuple[type[Exception], ...] = SCRIPT_ERRORS) -> int:
    """:func:`guarded` for a script's ``main``: 0 when ``work`` returns, 2 after its one error line."""
    try:
        guarded(work, catch)
    except SystemExit as stop:
        return int(stop.code or 0)
    return 0
