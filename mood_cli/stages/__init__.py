"""The pipeline's stages. Each module holds a typed config, a result, and one ``run`` function
that the CLI calls and that Python code and tests can call directly."""

__all__: list[str] = []
