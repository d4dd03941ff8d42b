"""The one exception type the CLI turns into a single line and exit code 2."""

__all__ = ["MoodError"]


class MoodError(Exception):
    """A problem with the user's input: the message names the problem and the fix.

    Example:
        >>> raise MoodError("data.h5 does not exist: pass the path written by `mood collect`")
    """
