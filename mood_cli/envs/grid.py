"""The paper's deterministic 15x15 grid as a gymnasium env, ``mood/Grid15x15-v0``.

Cells are numbered 0..224 row-major (cell = 15 row + col); the agent starts in cell 0 (top
left) and the episode terminates when it reaches the goal, cell 224 (bottom right), with
reward 1 on that step and 0 on every other. The four moves are left, down, right, up (the
FrozenLake order); a move into the border or into an obstacle leaves the agent in place.

Encoding, so that a flow over (s, a, s', r) and the continuous pipeline (a Gaussian policy
over a Box action space) can both use it:

- observation ``Box(3)`` = ``(row, col, cell)``: row and col make every move a +-1 change of one
  coordinate (learnable, and extrapolable to rows never seen); ``cell`` is the paper's state
  number, so the termination rule "at the goal" is one range test (``cell > 223.5``) in the
  format every env's rule uses, and the state-range split (``SplitConfig.states``) reads it;
- action ``Box(2)`` = ``(a_row, a_col)`` in [-1, 1]^2: the component of larger magnitude picks
  the axis (ties go to the row) and its sign the direction: ``a_row >= 0`` down, ``< 0`` up,
  ``a_col >= 0`` right, ``< 0`` left. :data:`MOVE_ACTIONS` are the canonical unit actions.

Example:
    >>> env = Grid15x15Env()
    >>> obs, _ = env.reset(seed=0)
    >>> obs.tolist(), move_of([0.2, 0.9]), next_cell(0, RIGHT)
    ([0.0, 0.0, 0.0], 2, 1)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = [
    "GRID_ID", "SIZE", "START", "GOAL", "LEFT", "DOWN", "RIGHT", "UP", "MOVES", "MOVE_ACTIONS", "LAYOUT",
    "OBSTACLES", "MAX_STEPS", "STATE_NAMES", "ACTION_NAMES", "TERMINATION", "Grid15x15Env", "move_of",
    "next_cell", "observation", "free_cells", "state_index", "exhaustive_transitions",
]

GRID_ID = "mood/Grid15x15-v0"
SIZE = 15
START, GOAL = 0, SIZE * SIZE - 1
LEFT, DOWN, RIGHT, UP = 0, 1, 2, 3
MOVES = ("left", "down", "right", "up")
_DELTA = {LEFT: (0, -1), DOWN: (1, 0), RIGHT: (0, 1), UP: (-1, 0)}
MOVE_ACTIONS = np.array([[0.0, -1.0], [1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]], dtype=np.float32)
MAX_STEPS = 200  # FrozenLake 8x8's limit; the shortest path from 0 to 224 takes 28 steps

# S start, G goal, # obstacle, . free; drawn the same way in docs/environments.md.
LAYOUT = (
    "S..............",
    "...#.....#.....",
    "...#.....#.....",
    "......#.....#..",
    ".##...#.....#..",
    "......#..####..",
    "...##..........",
    "....#...#....#.",
    "##..#...#....#.",
    "........###..#.",
    "..####.........",
    ".....#....##...",
    ".#........#..##",
    ".#...###.......",
    ".........#....G",
)
OBSTACLES = frozenset(r * SIZE + c for r, line in enumerate(LAYOUT) for c, ch in enumerate(line) if ch == "#")

STATE_NAMES = ("row", "col", "cell")
ACTION_NAMES = ("a_row", "a_col")
TERMINATION = ({"dims": [2], "low": -float("inf"), "high": GOAL - 0.5},)  # terminated: cell > 223.5


def move_of(action: Sequence[float] | np.ndarray) -> int:
    """The move (LEFT, DOWN, RIGHT or UP) that a continuous action ``(a_row, a_col)`` selects."""
    a_row, a_col = float(action[0]), float(action[1])
    if abs(a_row) >= abs(a_col):
        return DOWN if a_row >= 0 else UP
    return RIGHT if a_col >= 0 else LEFT


def next_cell(cell: int, move: int) -> int:
    """The deterministic dynamics: the cell after ``move``; the border and obstacles block."""
    dr, dc = _DELTA[move]
    r, c = divmod(cell, SIZE)
    r2, c2 = r + dr, c + dc
    if not (0 <= r2 < SIZE and 0 <= c2 < SIZE) or r2 * SIZE + c2 in OBSTACLES:
        return cell
    return r2 * SIZE + c2


def observation(cell: int) -> np.ndarray:
    """``(row, col, cell)`` as float32."""
    r, c = divmod(cell, SIZE)
    return np.array([r, c, cell], dtype=np.float32)


def free_cells() -> list[int]:
    """Every cell the agent can occupy (not an obstacle), in order."""
    return [s for s in range(SIZE * SIZE) if s not in OBSTACLES]


def state_index(observations: np.ndarray) -> np.ndarray:
    """The grid's state number (0..224) of a batch of observations (N, 3) -> (N,) int64."""
    return np.rint(np.asarray(observations)[:, 2]).astype(np.int64)


class Grid15x15Env(gym.Env):
    """The deterministic 15x15 grid; ``reset(options={"cell": s})`` starts anywhere that is free."""

    metadata = {"render_modes": ["ansi"]}

    def __init__(self, render_mode: str | None = None) -> None:
        self.render_mode = render_mode
        self.observation_space = gym.spaces.Box(low=np.zeros(3, np.float32),
                                                high=np.array([SIZE - 1, SIZE - 1, GOAL], np.float32),
                                                dtype=np.float32)
        self.action_space = gym.spaces.Box(low=-1.0, high=1.0, shape=(2,), dtype=np.float32)
        self.cell = START

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        cell = int((options or {}).get("cell", START))
        if not 0 <= cell <= GOAL or cell in OBSTACLES:
            raise ValueError(f"start cell {cell} is outside the grid or an obstacle")
        self.cell = cell
        return observation(cell), {"cell": cell}

    def step(self, action: Sequence[float] | np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        move = move_of(action)
        self.cell = next_cell(self.cell, move)
        at_goal = self.cell == GOAL
        return observation(self.cell), float(at_goal), at_goal, False, {"cell": self.cell, "move": MOVES[move]}

    def render(self) -> str:
        rows = [list(line.replace("S", ".")) for line in LAYOUT]
        r, c = divmod(self.cell, SIZE)
        rows[r][c] = "A"
        return "\n".join("".join(row) for row in rows)


def exhaustive_transitions() -> dict[str, np.ndarray]:
    """One transition per (free cell, move), stepped in the env itself: cells in order, moves LEFT..UP.

    Every pair is its own one-step episode; the action is the move's unit vector
    (:data:`MOVE_ACTIONS`), so a state-action pair of the data is a (cell, move) pair of the paper.
    """
    env = Grid15x15Env()
    rows: list[tuple[np.ndarray, np.ndarray, float, np.ndarray, bool]] = []
    for cell in free_cells():
        for move in range(len(MOVES)):
            obs, _ = env.reset(options={"cell": cell})
            nxt, reward, terminated, _, _ = env.step(MOVE_ACTIONS[move])
            rows.append((obs, MOVE_ACTIONS[move], reward, nxt, terminated))
    obs, act, rew, nxt, term = zip(*rows, strict=True)
    return {"observations": np.stack(obs), "actions": np.stack(act), "rewards": np.asarray(rew, np.float32),
            "next_observations": np.stack(nxt), "terminals": np.asarray(term, bool)}
