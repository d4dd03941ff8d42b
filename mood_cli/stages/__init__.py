"""The pipeline's stages. Each module holds a result and one ``run`` function that the CLI calls and
that Python code and tests can call directly; its typed config lives in :mod:`.configs` (torch-free,
the command line's one source of options) and is importable from the stage module too."""

__all__: list[str] = []
