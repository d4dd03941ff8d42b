"""The algorithms' hyper-parameters, torch-free, so the command line can show them without importing torch.

The defaults are the MOOD paper's where it sets them (Sec. IV-A: REINFORCE and PPO learning rates,
PPO's critic rate) and otherwise those of each algorithm's paper or reference implementation.
``mood train-policy`` exposes every field (:mod:`mood_cli.stages.configs`), with these defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, field

__all__ = ["ReinforceConfig", "PPOConfig", "OptiDICEConfig", "ActorCriticConfig", "IQLConfig", "TD3BCConfig",
           "CQLConfig", "ALGO_CONFIGS", "OFFLINE_ALGOS"]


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


@dataclass
class ActorCriticConfig:
    """What the offline actor-critics (IQL, TD3+BC, CQL) share; each paper sets these alike."""

    lr: float = field(default=3e-4, metadata={"help": "Learning rate of every network (Adam)."})
    tau: float = field(default=0.005, metadata={"help": "Polyak rate of the target networks."})
    gamma: float = field(default=0.99, metadata={"help": "Discount factor gamma."})
    hidden: tuple[int, ...] = field(default=(256, 256), metadata={"help": "Layer sizes of every network."})
    batch_size: int = field(default=256, metadata={"help": "Transitions per gradient step."})
    steps_per_episode: int = field(default=10, metadata={
        "help": "Gradient steps counted as one episode (the x-axis unit of metrics.csv and --eval-every)."})
    batch_episodes: int = field(default=10, metadata={"help": "Episodes of gradient steps between checks."})


@dataclass
class IQLConfig(ActorCriticConfig):
    """Implicit Q-Learning (Kostrikov, Nair and Levine, ICLR 2022), its MuJoCo locomotion settings."""

    expectile: float = field(default=0.7, metadata={"help": "Expectile tau of the value regression."})
    temperature: float = field(default=3.0, metadata={"help": "Inverse temperature beta of the advantage weights."})
    max_weight: float = field(default=100.0, metadata={"help": "Clip of the advantage weights exp(beta A)."})
    return_scale: float = field(default=1000.0, metadata={
        "help": "Rewards are multiplied by this over (max - min) of the data's episode returns."})


@dataclass
class TD3BCConfig(ActorCriticConfig):
    """TD3+BC (Fujimoto and Gu, NeurIPS 2021), the paper's settings (all D4RL tasks)."""

    td3_alpha: float = field(default=2.5, metadata={"help": "alpha of lambda = alpha / mean |Q|."})
    policy_noise: float = field(default=0.2, metadata={"help": "Std of the target policy's smoothing noise."})
    noise_clip: float = field(default=0.5, metadata={"help": "Clip of the smoothing noise."})
    policy_delay: int = field(default=2, metadata={"help": "Critic steps per actor (and target) step."})


@dataclass
class CQLConfig(ActorCriticConfig):
    """Conservative Q-Learning (Kumar et al., NeurIPS 2020), CQL(H) on SAC with a fixed min-Q weight."""

    lr: float = field(default=1e-4, metadata={"help": "Policy learning rate (Adam); also the entropy weight's."})
    critic_lr: float = field(default=3e-4, metadata={"help": "Critic learning rate (Adam)."})
    cql_weight: float = field(default=5.0, metadata={"help": "Weight alpha of the conservative (min-Q) term."})
    cql_actions: int = field(default=10, metadata={"help": "Actions sampled per source (uniform, pi(s), pi(s'))."})
    cql_temperature: float = field(default=1.0, metadata={"help": "Temperature of the logsumexp."})


#: Each algorithm's hyper-parameters.
ALGO_CONFIGS: dict[str, type] = {"reinforce": ReinforceConfig, "ppo": PPOConfig, "optidice": OptiDICEConfig,
                                 "iql": IQLConfig, "td3bc": TD3BCConfig, "cql": CQLConfig}
#: The algorithms that learn from a data set alone, taking gradient steps (no env, no world model).
OFFLINE_ALGOS = ("optidice", "iql", "td3bc", "cql")
