"""Models: shared layers, the causal normalizing flow, and the world models (:mod:`.worlds`) behind one interface."""

__all__: list[str] = []
