"""The algorithms' hyper-parameters, torch-free, so the command line can show them without importing torch.

The defaults are the MOOD paper's where it sets them (Sec. IV-A: REINFORCE and PPO learning rates,
PPO's critic rate) and otherwise those of each algorithm's paper or reference implementation.
``mood train-policy`` exposes every field (:mod:`mood_cli.stages.configs`), with these defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["ReinforceConfig", "PPOConfig", "OptiDICEConfig", "ALGO_CONFIGS"]


@dataclass
class ReinforceConfig:
    lr: float = field(default=1e-4, metadata={"help": "Policy learning rate (Adam)."})
    gamma: float = field(default=0.99, metadata={"help": "Discount factor gamma."})
    hidden: tuple[int, ...] = field(default=(64, 64), metadata={"help": "Policy layer sizes."})
    batch_episodes: int = field(default=50, metadata={"help": "Episodes rolled out side by side per batch."})
    episodes_per_update: int = field(default=1, metadata={"help": "Episodes per policy step within a batch."})
    max_grad_norm: float = field(default=10.0, metadata={"help": "Clip the global gradient norm to this."})


@dataclass
class PPOConfig:
    lr: float = field(default=1e-4, metadata={"help": "Policy learning rate (Adam)."})
    critic_lr: float = field(default=3e-3, metadata={"help": "Critic learning rate (Adam)."})
    gamma: float = field(default=0.99, metadata={"help": "Discount factor gamma."})
    gae_lambda: float = field(default=0.95, metadata={"help": "GAE lambda."})
    clip: float = field(default=0.2, metadata={"help": "Clip range epsilon of the surrogate objective."})
    epochs: int = field(default=2, metadata={"help": "SGD passes over each batch."})
    minibatch_size: int = field(default=256, metadata={"help": "Steps per minibatch."})
    max_grad_norm: float = field(default=0.5, metadata={"help": "Clip the global gradient norm to this."})
    hidden: tuple[int, ...] = field(default=(64, 64), metadata={"help": "Policy and critic layer sizes."})
    batch_episodes: int = field(default=10, metadata={"help": "Episodes rolled out per update."})
    ood_bootstrap: bool = field(default=True, metadata={
        "help": "At an OOD truncation bootstrap from the value of the rejected next state (False: end the "
                "return there, as a termination does)."})


@dataclass
class OptiDICEConfig:
    alpha: float = field(default=0.1, metadata={"help": "Divergence weight alpha."})
    gamma: float = field(default=0.99, metadata={"help": "Discount factor gamma."})
    lr: float = field(default=3e-4, metadata={"help": "Learning rate of nu, e and the policy (Adam)."})
    hidden: tuple[int, ...] = field(default=(256, 256), metadata={"help": "Layer sizes of the nu and e networks."})
    batch_size: int = field(default=512, metadata={"help": "Transitions per gradient step."})
    reward_scale: float = field(default=0.1, metadata={"help": "Scale of the standardised rewards."})
    steps_per_episode: int = field(default=10, metadata={"help": "Gradient steps counted as one episode."})
    batch_episodes: int = field(default=10, metadata={"help": "Episodes of gradient steps between checks."})


#: Each algorithm's hyper-parameters.
ALGO_CONFIGS: dict[str, type] = {"reinforce": ReinforceConfig, "ppo": PPOConfig, "optidice": OptiDICEConfig}
