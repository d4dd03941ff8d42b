"""``python -m mood_cli``: the ``mood`` command line."""

from mood_cli.cli.app import main

__all__: list[str] = []

if __name__ == "__main__":
    main()
