"""mood: model-based offline RL with causal normalizing flows (MOOD-CRL).

The package is layered, data flowing one way; a module imports only from layers to its left::

    core -> data -> envs -> graphs -> models -> agents -> stages -> cli

- :mod:`mood_cli.core`: errors, atomic artifacts and provenance, run folders, resume, the fit loop;
- :mod:`mood_cli.data`: data sets (HDF5, D4RL, Minari) and their validation;
- :mod:`mood_cli.envs`: env facts, real envs, batched rollouts, the paper's grid;
- :mod:`mood_cli.graphs`: the causal-graph format, checking, deriving and drawing;
- :mod:`mood_cli.models`: layers, the causal flow, and the world models behind one interface;
- :mod:`mood_cli.agents`: the policy, REINFORCE, PPO, OptiDICE, the training loop, evaluation;
- :mod:`mood_cli.stages`: one pure function per subcommand, each with a typed config;
- :mod:`mood_cli.cli`: the thin ``mood`` command line built from those configs.

Importing the package registers two gymnasium ids by name only (nothing heavy is imported until
an env is made): ``mood/Grid15x15-v0`` (the paper's grid) and ``mood/World-v0`` (any world checkpoint).
"""

import gymnasium as _gym

from mood_cli._version import __version__

__all__ = ["__version__"]

# (id, entry point, time limit); the grid's limit is envs.grid.MAX_STEPS (a test checks they agree)
for _id, _entry, _limit in (("mood/Grid15x15-v0", "mood_cli.envs.grid:Grid15x15Env", 200),
                            ("mood/World-v0", "mood_cli.models.worlds.gym_env:WorldEnv", None)):
    if _id not in _gym.registry:
        _gym.register(id=_id, entry_point=_entry, max_episode_steps=_limit)
