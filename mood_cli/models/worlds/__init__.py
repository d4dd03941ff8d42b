"""World models, one module per kind, behind one interface, and the registry that rebuilds any of them.

Every kind implements :class:`~mood_cli.models.worlds.base.WorldModel` (``step(s, a) -> s', r, done, log_p``):

- ``flow`` (:mod:`.flow`): MOOD-CRL with a causal graph, MOOD-RL without one;
- ``mlp`` (:mod:`.mlp`): a deterministic MLP dynamics model;
- ``mopo`` (:mod:`.mopo`): MOPO's probabilistic ensemble with its uncertainty-penalised reward.

:func:`world_from_checkpoint` rebuilds any of them from its checkpoint dictionary, no flags needed,
with the termination classifier ``fit-mapper`` learned where the env's rule is unknown.
"""

from __future__ import annotations

from typing import Any

from mood_cli.core.errors import MoodError
from mood_cli.models.termination import TerminationClassifier
from mood_cli.models.worlds.base import WorldModel
from mood_cli.models.worlds.flow import FlowWorld
from mood_cli.models.worlds.mlp import MLPWorld
from mood_cli.models.worlds.mopo import MopoWorld

__all__ = ["WORLD_KINDS", "world_from_checkpoint", "WorldModel"]

WORLD_KINDS: dict[str, type[WorldModel]] = {"flow": FlowWorld, "mlp": MLPWorld, "mopo": MopoWorld}


def world_from_checkpoint(blob: dict[str, Any]) -> WorldModel:
    """Rebuild any world model from its checkpoint dictionary (no flags needed)."""
    kind = blob.get("world_kind")
    if kind not in WORLD_KINDS:
        raise MoodError(f"world kind {kind!r} is not one of {', '.join(WORLD_KINDS)}: the checkpoint was written "
                        "by another program or a newer mood; refit it with `mood fit-mapper`")
    world = WORLD_KINDS[kind].from_checkpoint(blob)
    if blob.get("termination_model") is not None:  # a rule learned from the data by fit-mapper
        world.termination_model = TerminationClassifier.from_checkpoint(blob["termination_model"])
    return world
