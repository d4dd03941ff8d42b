"""The ``mood`` command line: thin wrappers that parse options into a stage config and call it."""

from mood_cli.cli.app import app, main

__all__ = ["app", "main"]
