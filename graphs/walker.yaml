# Causal graph of Walker2d-v5 over the transition tuple (s, a, s', r).
#
# Variables (gymnasium v5 observation layout: qpos[1:9] then qvel[0:9]; the x position qpos[0] is not
# observed; velocities are clipped to +-10; dt = 4 RK4 substeps of 2 ms = 0.008 s):
#   z, pitch                                 qpos[1], qpos[2]  torso height (slide) and angle (hinge)
#   thigh_right, leg_right, foot_right       qpos[3:6]   hinge angles of the right leg
#   thigh_left, leg_left, foot_left          qpos[6:9]   hinge angles of the left leg
#   vx, vz, vpitch                           qvel[0:3]   torso velocities (vx: the forward speed)
#   v<joint> for the six hinges              qvel[3:9]
#   a_<joint>: torques on the six hinges (gear 100, range [-1, 1])
# The next-state variables are next_<name>; `reward` is r_t.
#
# The edges are exactly those of `mood graph derive --env Walker2d-v5` (default --threshold 0.1;
# tests/test_graph_cli.py checks it). Two legs hang from one floating torso. The tree alone would keep
# them apart, but the torso is light next to the legs: a hip torque mostly turns the torso, which turns the
# other hip's relative angle. The normalised inverse inertia |M^-1_ij| / sqrt(M^-1_ii M^-1_jj), maximised
# over 33 poses, is 0.92 between the two hips, 0.43-0.46 between a hip or knee and the other leg's knee
# or hip, 0.17-0.20 between a foot and the other leg's hip or knee, and only 0.07 between the two feet:
# that pair is the only independence in the dynamics block (each foot's next state does not depend on the
# other foot's angle, velocity or torque). The closed loop through the floor in double stance couples the
# feet too, but only while both touch the ground, so the graph leaves it out.
env: Walker2d-v5
description: Walker2d, a planar biped; physics from the MuJoCo model's inertia and tree, the v5 reward and health rules.
state: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch, vthigh_right,
        vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left]
action: [a_thigh_right, a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
parents:

  # Policy: the actions are chosen from the whole observed state (paper Fig. 1a).
  a_thigh_right: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                  vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left]
  a_leg_right: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left]
  a_foot_right: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                 vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left]
  a_thigh_left: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                 vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left]
  a_leg_left: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
               vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left]
  a_foot_left: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left]

  # Torso (the floating base, the root of the kinematic tree). Its accelerations collect the reaction of every
  # hinge torque, gravity and the ground contacts of all seven bodies: they depend on every velocity, every
  # actuator and every observed position (the angles set the inertia and the centre of mass; z and pitch set
  # where the bodies meet the floor; the x position does not matter on a uniform floor). Within one step the
  # velocity changes over 4 RK4 substeps, so each next position depends on its own position and on the same
  # causes as its velocity.
  next_z: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
           vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right, a_leg_right,
           a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_pitch: [pitch, z, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
               vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
               a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_vx: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
            vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right, a_leg_right,
            a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_vz: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
            vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right, a_leg_right,
            a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_vpitch: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]

  # Right hip and knee: coupled to the torso and the right foot through the tree, and to the whole left leg
  # through the light torso (inverse inertia with the left hip, knee and foot: 0.92, 0.43, 0.20 for the right
  # hip; 0.46, 0.46, 0.18 for the right knee), so every angle, velocity and torque is a parent. Gravity
  # enters through the orientation (pitch and the angles above), the ground contacts through z, pitch and the
  # leg's angles, the range limits through each joint's own angle.
  next_thigh_right: [thigh_right, z, pitch, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                     vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                     a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_vthigh_right: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                      vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                      a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_leg_right: [leg_right, z, pitch, thigh_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                   vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                   a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_vleg_right: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                    vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                    a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]

  # Right foot: the torso and the right leg through the tree; the left hip and knee through the torso (0.18,
  # 0.17); not the left foot (0.07, below the 0.1 threshold): its angle, velocity and torque are not parents.
  next_foot_right: [foot_right, z, pitch, thigh_right, leg_right, thigh_left, leg_left, vx, vz, vpitch,
                    vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, a_thigh_right, a_leg_right,
                    a_foot_right, a_thigh_left, a_leg_left]
  next_vfoot_right: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, vx, vz, vpitch,
                     vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, a_thigh_right, a_leg_right,
                     a_foot_right, a_thigh_left, a_leg_left]

  # Left hip and knee: the mirror image of the right ones (the model is symmetric).
  next_thigh_left: [thigh_left, z, pitch, thigh_right, leg_right, foot_right, leg_left, foot_left, vx, vz, vpitch,
                    vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                    a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_vthigh_left: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                     vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                     a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_leg_left: [leg_left, z, pitch, thigh_right, leg_right, foot_right, thigh_left, foot_left, vx, vz, vpitch,
                  vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                  a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]
  next_vleg_left: [z, pitch, thigh_right, leg_right, foot_right, thigh_left, leg_left, foot_left, vx, vz, vpitch,
                   vthigh_right, vleg_right, vfoot_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right,
                   a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left]

  # Left foot: the mirror image of the right foot; the right foot is not a parent.
  next_foot_left: [foot_left, z, pitch, thigh_right, leg_right, thigh_left, leg_left, vx, vz, vpitch, vthigh_right,
                   vleg_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right, a_leg_right, a_thigh_left,
                   a_leg_left, a_foot_left]
  next_vfoot_left: [z, pitch, thigh_right, leg_right, thigh_left, leg_left, foot_left, vx, vz, vpitch, vthigh_right,
                    vleg_right, vthigh_left, vleg_left, vfoot_left, a_thigh_right, a_leg_right, a_thigh_left,
                    a_leg_left, a_foot_left]

  # Reward (v5): healthy_reward 1 while healthy (0 on the terminating step) + (x_after - x_before) / dt -
  # 1e-3 |a|^2. The x displacement over the 4 substeps lies between vx and next_vx: next_vx alone explains
  # R^2 = 0.94 of the forward term on random-action transitions, vx and next_vx together 0.9993. Control
  # cost: every action. Healthy: 0.8 < z < 2 and -1 < pitch < 1 on the next state.
  reward: [vx, next_vx, a_thigh_right, a_leg_right, a_foot_right, a_thigh_left, a_leg_left, a_foot_left, next_z,
           next_pitch]
