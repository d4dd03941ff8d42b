# Causal graph of the paper's deterministic 15x15 grid (mood/Grid15x15-v0) over (s, a, s', r).
#
# Encoding (docs/environments.md has the obstacle layout and the reasons):
#   row, col   the agent's position, 0..14 each (row 0 at the top): every move changes one of them by 1,
#              so a flow can model a move as a shift and carry it to rows it never saw (the paper's test
#              states s < 45 are the top three rows, absent from the training data)
#   cell       the paper's state number 15 row + col (0..224): the goal test "cell > 223.5" is one range
#              test, the termination-rule format of every env, and the state-range split reads it
#   a_row      vertical push in [-1, 1]: >= 0 down, < 0 up
#   a_col      horizontal push in [-1, 1]: >= 0 right, < 0 left
#              the component of larger magnitude picks the move (ties go to a_row), so a Gaussian policy
#              over Box(2) chooses among left/down/right/up and a flow sees the move as two numbers
# The next-state variables are next_<name>; `reward` is r_t (1 on reaching the goal, else 0).
env: mood/Grid15x15-v0
description: 15x15 deterministic grid (start 0, goal 224, obstacles and border block); a move shifts row or col.
state: [row, col, cell]
action: [a_row, a_col]
parents:
  # Policy: the actions are chosen from the observed state (paper Fig. 1a).
  a_row: [row, col, cell]
  a_col: [row, col, cell]

  # Dynamics: which axis moves depends on both action components (the larger one wins); whether the move
  # happens depends on the border (row 0 / 14 for up / down, col 0 / 14 for left / right) and on the
  # obstacles, which sit at particular (row, col) pairs: so each next coordinate depends on both
  # coordinates and both action components. `cell` adds nothing that row and col do not say.
  next_row: [row, col, a_row, a_col]
  next_col: [row, col, a_row, a_col]

  # The state number is a deterministic function of the new position, 15 next_row + next_col: an exact
  # affine map that extrapolates to cells never seen. (It costs no extra pass: it sits in the same
  # generation as the reward.)
  next_cell: [next_row, next_col]

  # Reward: 1 exactly when the new position is the goal (14, 14), which also ends the episode.
  reward: [next_row, next_col]
