"""mood: model-based offline RL with causal normalizing flows (MOOD-CRL).

The package is a set of small modules, one per concern, and a thin `mood` CLI
(:mod:`mood_cli.cli`) whose subcommands call the pure stage functions in
:mod:`mood_cli.stages`.
"""

__all__ = ["__version__"]

__version__ = "0.1.0"

from .grid import register as _register_grid  # noqa: E402 - the version must exist first

_register_grid()  # gymnasium id mood/Grid15x15-v0

from .world_env import register as _register_world  # noqa: E402  (after __version__, which it reads)

_register_world()
