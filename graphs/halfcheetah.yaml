# Causal graph of HalfCheetah-v5 over the transition tuple (s, a, s', r).
#
# Variables (gymnasium v5 observation layout: qpos[1:9] then qvel[0:9]; the x position qpos[0] is not
# observed; velocities are not clipped; dt = 5 semi-implicit Euler substeps of 10 ms = 0.05 s):
#   z, pitch                  qpos[1], qpos[2]  torso height (slide) and angle (hinge)
#   bthigh, bshin, bfoot      qpos[3:6]   hinge angles of the back leg
#   fthigh, fshin, ffoot      qpos[6:9]   hinge angles of the front leg
#   vx, vz, vpitch            qvel[0:3]   torso velocities (vx: the forward speed)
#   v<joint> for the six hinges qvel[3:9]
#   a_<joint>: torques on the six hinges (gears 120, 90, 60, 120, 60, 30; range [-1, 1])
# The next-state variables are next_<name>; `reward` is r_t.
#
# The edges are exactly those of `mood graph derive --env HalfCheetah-v5` (default --threshold 0.1;
# tests/test_graph_cli.py checks it). Two legs hang from one heavy floating torso, so a torque at one leg
# mostly turns that leg: the normalised inverse inertia |M^-1_ij| / sqrt(M^-1_ii M^-1_jj), maximised over
# 33 poses, is 0.27 between the two thighs, 0.12-0.14 between a thigh and the other leg's shin, and at most
# 0.06 for every other pair of joints in different legs. Those pairs stay apart: neither foot depends on
# any joint of the other leg, and the two shins do not depend on each other. The closed loop through the
# floor when both feet touch it couples the legs too, but only then, so the graph leaves it out.
env: HalfCheetah-v5
description: HalfCheetah, a planar runner; physics from the MuJoCo model's inertia and tree, and the v5 reward.
state: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
        vfshin, vffoot]
action: [a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin, a_ffoot]
parents:

  # Policy: the actions are chosen from the whole observed state (paper Fig. 1a).
  a_bthigh: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
             vfshin, vffoot]
  a_bshin: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
            vfshin, vffoot]
  a_bfoot: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
            vfshin, vffoot]
  a_fthigh: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
             vfshin, vffoot]
  a_fshin: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
            vfshin, vffoot]
  a_ffoot: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
            vfshin, vffoot]

  # Torso (the floating base, the root of the kinematic tree). Its accelerations collect the reaction of every
  # hinge torque, gravity and the ground contacts of all seven bodies (head and torso included): they depend
  # on every velocity, every actuator and every observed position (the angles set the inertia and the centre
  # of mass; z and pitch set where the bodies meet the floor; x does not matter on a uniform floor). Within
  # one step the velocity changes over 5 semi-implicit Euler substeps (v' = v + h a, then q' = q + h v'), so
  # each next position depends on its own position and on the same causes as its velocity.
  next_z: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
           vfshin, vffoot, a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin, a_ffoot]
  next_pitch: [pitch, z, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot,
               vfthigh, vfshin, vffoot, a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin, a_ffoot]
  next_vx: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
            vfshin, vffoot, a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin, a_ffoot]
  next_vz: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
            vfshin, vffoot, a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin, a_ffoot]
  next_vpitch: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot,
                vfthigh, vfshin, vffoot, a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin, a_ffoot]

  # Back thigh: the torso and the back shin and foot through the tree; the front thigh (0.27) and front shin
  # (0.12) through the torso. Gravity enters through the orientation, the ground contacts through z, pitch
  # and the leg's angles, the range limit through its own angle.
  next_bthigh: [bthigh, z, pitch, bshin, bfoot, fthigh, fshin, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
                vfshin, a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin]
  next_vbthigh: [z, pitch, bthigh, bshin, bfoot, fthigh, fshin, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh,
                 vfshin, a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin]

  # Back shin: the torso, back thigh and back foot through the tree; the front thigh through the torso (0.14).
  next_bshin: [bshin, z, pitch, bthigh, bfoot, fthigh, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh, a_bthigh,
               a_bshin, a_bfoot, a_fthigh]
  next_vbshin: [z, pitch, bthigh, bshin, bfoot, fthigh, vx, vz, vpitch, vbthigh, vbshin, vbfoot, vfthigh, a_bthigh,
                a_bshin, a_bfoot, a_fthigh]

  # Back foot: the torso, back thigh and back shin through the tree only (at most 0.02 with any front joint).
  next_bfoot: [bfoot, z, pitch, bthigh, bshin, vx, vz, vpitch, vbthigh, vbshin, vbfoot, a_bthigh, a_bshin, a_bfoot]
  next_vbfoot: [z, pitch, bthigh, bshin, bfoot, vx, vz, vpitch, vbthigh, vbshin, vbfoot, a_bthigh, a_bshin, a_bfoot]

  # Front thigh: the torso and the front shin and foot through the tree; the back thigh (0.27) and back shin
  # (0.14) through the torso.
  next_fthigh: [fthigh, z, pitch, bthigh, bshin, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vfthigh, vfshin,
                vffoot, a_bthigh, a_bshin, a_fthigh, a_fshin, a_ffoot]
  next_vfthigh: [z, pitch, bthigh, bshin, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vbshin, vfthigh, vfshin,
                 vffoot, a_bthigh, a_bshin, a_fthigh, a_fshin, a_ffoot]

  # Front shin: the torso, front thigh and front foot through the tree; the back thigh through the torso (0.12).
  next_fshin: [fshin, z, pitch, bthigh, fthigh, ffoot, vx, vz, vpitch, vbthigh, vfthigh, vfshin, vffoot, a_bthigh,
               a_fthigh, a_fshin, a_ffoot]
  next_vfshin: [z, pitch, bthigh, fthigh, fshin, ffoot, vx, vz, vpitch, vbthigh, vfthigh, vfshin, vffoot, a_bthigh,
                a_fthigh, a_fshin, a_ffoot]

  # Front foot: the torso, front thigh and front shin through the tree only (at most 0.02 with any back joint).
  next_ffoot: [ffoot, z, pitch, fthigh, fshin, vx, vz, vpitch, vfthigh, vfshin, vffoot, a_fthigh, a_fshin, a_ffoot]
  next_vffoot: [z, pitch, fthigh, fshin, ffoot, vx, vz, vpitch, vfthigh, vfshin, vffoot, a_fthigh, a_fshin, a_ffoot]

  # Reward (v5): forward_reward (x_after - x_before) / dt - 0.1 |a|^2; no healthy term, no termination. Over
  # the 5 substeps the velocity changes a lot: next_vx alone explains R^2 = 0.86 of the forward term on
  # random-action transitions, vx and next_vx together 0.986. Control cost: every action.
  reward: [vx, next_vx, a_bthigh, a_bshin, a_bfoot, a_fthigh, a_fshin, a_ffoot]
