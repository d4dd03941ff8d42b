"""Foundations of every layer: the error boundary, atomic artifacts, provenance, run folders, resume, the fit loop."""

__all__: list[str] = []
