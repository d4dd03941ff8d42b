"""Causal graphs over (s, a, s', r): the YAML format (:mod:`.format`), checking against an env, deriving, drawing."""

__all__: list[str] = []
