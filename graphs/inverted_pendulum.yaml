# Causal graph of InvertedPendulum-v5 over the transition tuple (s, a, s', r).
#
# Variables (gymnasium v5 observation layout, dt = 0.04 s):
#   cart_x       qpos[0]  slider position of the cart (m)
#   pole_angle   qpos[1]  hinge angle of the pole from upright (rad)
#   cart_vel     qvel[0]  cart velocity
#   pole_angvel  qvel[1]  pole angular velocity
#   force        the actuator's force on the cart (gear 100, range [-3, 3])
# The next-state variables are next_<name>; `reward` is r_t.
# `parents` lists, for each child, the variables that cause it (child: [parents]).
env: InvertedPendulum-v5
description: Cart-pole; physics from the equations of motion of a cart with a hinged pole.
state: [cart_x, pole_angle, cart_vel, pole_angvel]
action: [force]
parents:
  # The policy acts on the observed state: state causes action (paper Fig. 1a).
  force: [cart_x, pole_angle, cart_vel, pole_angvel]

  # Kinematics: over one step a position integrates its own velocity, and the velocity
  # itself changes within the step under the force (semi-implicit Euler in MuJoCo), so the
  # next position depends on position, velocity and the force that accelerates it.
  next_cart_x: [cart_x, cart_vel, force]
  next_pole_angle: [pole_angle, pole_angvel, cart_vel, force]

  # Dynamics (Newton): the force accelerates the cart; the cart and pole are coupled
  # through the hinge, so each acceleration depends on the pole's angle (gravity torque
  # and the direction of the coupling) and angular velocity (centripetal terms). The
  # cart's position does not enter the equations of motion (the rail is uniform).
  next_cart_vel: [cart_vel, pole_angle, pole_angvel, force]
  next_pole_angvel: [pole_angvel, pole_angle, cart_vel, force]

  # Reward: +1 while the pole stays up (|next angle| <= 0.2), 0 on the step that ends the
  # episode, so the reward depends only on the next angle.
  reward: [next_pole_angle]
