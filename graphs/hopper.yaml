# Causal graph of Hopper-v5 over the transition tuple (s, a, s', r).
#
# Variables (gymnasium v5 observation layout: qpos[1:6] then qvel[0:6]; the x position qpos[0] is not
# observed; velocities are clipped to +-10; dt = 4 RK4 substeps of 2 ms = 0.008 s):
#   z, pitch           qpos[1], qpos[2]  torso height (slide rootz) and angle (hinge rooty)
#   thigh, leg, foot   qpos[3:6]         hinge angles of the one leg (thigh_joint, leg_joint, foot_joint)
#   vx, vz, vpitch     qvel[0:3]         torso velocities (vx: the forward speed the reward pays for)
#   vthigh, vleg, vfoot qvel[3:6]        joint angular velocities
#   a_thigh, a_leg, a_foot               torques on the three hinges (gear 200, range [-1, 1])
# The next-state variables are next_<name>; `reward` is r_t.
#
# The edges are exactly those of `mood graph derive --env Hopper-v5` (tests/test_graph_cli.py checks it);
# the comments below give the physics of each group. The hopper is one chain torso - thigh - leg - foot on a
# floating base, so every joint is an ancestor or a descendant of every other: the joint-space inertia
# couples them all, and the dynamics block (s, a) -> s' is dense. The structure the graph adds is in the
# generations (next states are independent given s and a: the simulator is deterministic) and the reward.
env: Hopper-v5
description: Hopper, a planar one-legged robot; physics from the MuJoCo model's tree, the v5 reward and health rules.
state: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot]
action: [a_thigh, a_leg, a_foot]
parents:

  # Policy: the actions are chosen from the whole observed state (paper Fig. 1a).
  a_thigh: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot]
  a_leg: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot]
  a_foot: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot]

  # Torso (the floating base, the root of the kinematic tree). Its accelerations collect the reaction of every
  # hinge torque, gravity and the ground contacts of all four bodies, so they depend on every velocity, every
  # actuator and every observed position: the hinge angles set the inertia and where the centre of mass is;
  # z and pitch set where the bodies meet the floor (the x position does not matter: the floor is uniform).
  # Within one step the velocity changes over 4 RK4 substeps, so each next position depends on its own
  # position and on the same causes as its velocity (not only on its velocity).
  next_z: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_pitch: [pitch, z, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_vx: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_vz: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_vpitch: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]

  # Leg joints. On a single chain each hinge is coupled to all other joints through the inertia matrix (a torque
  # at the knee turns the thigh and the torso, and the reverse), its acceleration depends on gravity through
  # the orientation of its body (pitch and the angles above it), on the ground contact of the foot and leg
  # (z, pitch and all angles place them), and on all three torques. Joint range limits act on each angle's
  # own position. Next angles: own angle plus the causes of the velocity (it changes within the 4 substeps).
  next_thigh: [thigh, z, pitch, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_vthigh: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_leg: [leg, z, pitch, thigh, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_vleg: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_foot: [foot, z, pitch, thigh, leg, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]
  next_vfoot: [z, pitch, thigh, leg, foot, vx, vz, vpitch, vthigh, vleg, vfoot, a_thigh, a_leg, a_foot]

  # Reward (v5): healthy_reward 1 while healthy (0 on the terminating step) + forward_reward (x_after -
  # x_before) / dt - 1e-3 |a|^2. The x displacement over the 4 substeps lies between vx and next_vx: next_vx
  # alone explains R^2 = 0.987 of the forward term on random-action transitions, vx and next_vx together
  # 0.9999. Control cost: every action. Healthy: z > 0.7 and |pitch| < 0.2 on the next state. Left out: the
  # healthy check |s[1:]| < 100, which the clipped velocities and the joint ranges keep from binding.
  reward: [vx, next_vx, a_thigh, a_leg, a_foot, next_z, next_pitch]
