"""The paper's experiment, as constants: its settings, methods, envs and the final returns it reports.

The returns are read off the paper's result figure (Sec. IV-B, Fig. 7) by eye, about +-10%.
"""

from __future__ import annotations

__all__ = ["SETTINGS", "METHODS", "PAPER_METHODS", "OFFLINE_METHODS", "OFFLINE_LABELS", "COLORS", "PAPER", "PAPER_ENVS"]


SETTINGS = ("reinforce-low", "ppo-low", "ppo-medium")


#: The paper's methods, in the order of its numbers in :data:`PAPER`.
PAPER_METHODS = ("Online", "MOOD-CRL", "MOOD-RL", "MOPO", "MLP", "OptiDICE")
#: Every method of the grid: the paper's, then the standard offline model-free baselines the paper does not run.
METHODS = (*PAPER_METHODS, "IQL", "TD3+BC", "CQL")
#: The methods that learn from a data set alone: one run serves every setting of its data quality.
OFFLINE_METHODS = ("OptiDICE", "IQL", "TD3+BC", "CQL")
#: The method name of each ``train-policy --algo`` that learns from the data alone.
OFFLINE_LABELS = {"optidice": "OptiDICE", "iql": "IQL", "td3bc": "TD3+BC", "cql": "CQL"}


COLORS = {"Online": "tab:blue", "MOOD-CRL": "tab:red", "MOOD-RL": "tab:orange", "MOPO": "tab:brown",
          "MLP": "tab:green", "OptiDICE": "tab:purple", "IQL": "tab:pink", "TD3+BC": "tab:olive", "CQL": "tab:cyan"}


# The paper's final returns (Fig. 7), read off the figure by eye (about +-10%), for side-by-side tables: one per
# method of PAPER_METHODS, then the top 10% of the data.
PAPER = {
    ("InvertedPendulum", "reinforce-low"): (490, 420, 340, 55, 40, 215, 150),
    ("InvertedPendulum", "ppo-low"): (775, 760, 560, 510, 190, 170, 150),
    ("InvertedPendulum", "ppo-medium"): (775, 935, 960, 20, 20, 120, 220),
    ("Hopper", "reinforce-low"): (245, 285, 235, 195, 70, 120, 140),
    ("Hopper", "ppo-low"): (565, 280, 215, 215, 55, 120, 140),
    ("Hopper", "ppo-medium"): (565, 400, 310, 270, 45, 200, 200),
    ("Walker2d", "reinforce-low"): (285, 235, 65, 0, 0, 275, 145),
    ("Walker2d", "ppo-low"): (245, 280, 185, 0, 0, 190, 145),
    ("Walker2d", "ppo-medium"): (245, 245, 225, 0, 8, 265, 370),
    ("HalfCheetah", "reinforce-low"): (450, 170, -120, -340, 490, 0, 0),
    ("HalfCheetah", "ppo-low"): (340, 620, -70, 270, 10, 0, 0),
    ("HalfCheetah", "ppo-medium"): (340, 260, 75, 80, 240, 0, 80),
}


PAPER_ENVS = ("InvertedPendulum", "Hopper", "Walker2d", "HalfCheetah")
