"""The one exception type the CLI turns into a single line and exit code 2."""

import sys
from collections.abc import Callable

__all__ = ["MoodError", "script_exit"]


class MoodError(Exception):
    """A problem with the user's input: the message names the problem and the fix.

    Example:
        >>> raise MoodError("data.h5 does not exist: pass the path written by `mood collect`")
    """


def script_exit(work: Callable[[], str]) -> int:
    """Run a script's ``work``: print the line it returns and give 0, or one ``error:`` line and 2.

    A bad input (``MoodError``, ``ValueError``, ``OSError``) never shows a traceback, as in the CLI.
    """
    try:
        message = work()
    except (MoodError, ValueError, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(message)
    return 0
