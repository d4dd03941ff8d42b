"""World models, one module per kind, behind one interface, and the registry that rebuilds any of them.

Every kind implements :class:`~mood_cli.models.worlds.base.WorldModel` (``step(s, a) -> s', r, done, log_p``):

- ``flow`` (:mod:`.flow`): MOOD-CRL with a causal graph, MOOD-RL without one;
- ``mlp`` (:mod:`.mlp`): a deterministic MLP dynamics model;
- ``mopo`` (:mod:`.mopo`): MOPO's probabilistic ensemble with its uncertainty-penalised reward.

:func:`world_from_checkpoint` rebuilds any of them from its checkpoint dictionary, no flags needed,
with the termination classifier ``fit-mapper`` learned where the env's rule is unknown.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mood_cli.core.artifacts import load_checkpoint
from mood_cli.core.errors import MoodError
from mood_cli.models.termination import TerminationClassifier
from mood_cli.models.worlds.base import StateBox, WorldModel
from mood_cli.models.worlds.flow import FlowWorld
from mood_cli.models.worlds.mlp import MLPWorld
from mood_cli.models.worlds.mopo import MopoWorld

__all__ = ["WORLD_KINDS", "world_from_checkpoint", "WorldModel", "check_world", "load_world"]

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
    if blob.get("state_box") is not None:  # fit-mapper --state-box: steps leaving it are cut
        world.box = StateBox.from_checkpoint(blob["state_box"])
    return world


def check_world(blob: dict[str, Any], path: str | Path, env_id: str | None, dims: tuple[int, int] | None,
                source: str, fix: str, what: str = "world") -> None:
    """Refuse a world checkpoint that is not of ``env_id`` or not of ``dims`` = (|s|, |a|) (None: not checked).

    ``source`` names what the world is compared with (a data set's path), ``what`` the world in the error
    line (e.g. ``--support world``), and ``fix`` ends it.
    """
    facts = blob.get("facts") or {}
    if env_id and facts.get("env_id") != env_id:
        raise MoodError(f"{what} {path} was fitted on {facts.get('env_id')} but {source} was collected on {env_id}: "
                        f"{fix}")
    if dims is not None and (facts.get("obs_dim"), facts.get("act_dim")) != tuple(dims):
        raise MoodError(f"{source} has {dims[0]}/{dims[1]} state/action dimensions but {what} {path} has "
                        f"{facts.get('obs_dim')}/{facts.get('act_dim')}: {fix}")


def load_world(path: str | Path, env_id: str | None = None, dims: tuple[int, int] | None = None,
               source: str = "the data set", fix: str = "pass a data set of the world's env",
               what: str = "world") -> tuple[WorldModel, dict]:
    """A world checkpoint (loaded with ``weights_only=True``), checked by :func:`check_world`, in eval mode,
    and its dictionary."""
    blob = load_checkpoint(path, "world")
    check_world(blob, path, env_id, dims, source, fix, what)
    return world_from_checkpoint(blob).eval(), blob
