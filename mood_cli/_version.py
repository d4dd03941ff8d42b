"""The package version (a leaf: it imports nothing, so any module may read it)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
