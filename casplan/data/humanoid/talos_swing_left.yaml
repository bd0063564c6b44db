# Talos swings its left foot forward standing on the right one: a phase of
# casplan.humanoid.plan_walk (talos_swing_right.yaml is its mirror).
#
# Built once and re-solved with new term parameters for every step of a walk (no recompile):
#   start         the first waypoint (18 values: the floating base and the legs)
#   stance_sole   (x, y, yaw) of the right sole on the ground, held at t = 1 … 6
#   swing_target  (x, y, yaw) where the left sole lands at t = 6
#   support       the right foot's support polygon (zmp polygon parameter) at t = 1 … 6
# The left sole's corners stay above the ground at t = 1 … 5 and 3 cm above it at t = 2 … 4.
# The defaults: half-sitting on both feet, the left foot lands where it stands (this file alone
# lifts the left foot and puts it back).
robot:
  model: talos
  named_state: half_sitting
  place_on_ground: [left_sole_link, right_sole_link]
basic_info: {n_steps: 7, manip: floating_base+all_legs, start_fixed: false}
costs:
  - {type: joint_vel, params: {coeffs: [1]}}
constraints:
  - {type: joint, name: start, params: {timestep: 0, parameter: start}}
  - {type: sole_pose, name: stance sole, params: {link: right_sole_link, parameter: stance_sole,
                                                  timestep: [1, 2, 3, 4, 5, 6]}}
  - {type: sole_pose, name: swing target, params: {link: left_sole_link, parameter: swing_target,
                                                   timestep: 6}}
  - {type: zmp, name: support, params: {planted_links: [right_sole_link], parameter: support,
                                        timestep: [1, 2, 3, 4, 5, 6], margin: 0.02}}
  - {type: foot_height, name: swing above ground, params: {link: left_sole_link,
                                                           timestep: [1, 2, 3, 4, 5]}}
  - {type: foot_height, name: swing clearance, params: {link: left_sole_link, clearance: 0.03,
                                                        timestep: [2, 3, 4]}}
  - type: collision
    name: self-collision
    params:
      coeffs: [1]
      dist_pen: [0.005]
      continuous: false
      max_contacts: 4
      query_distance: 0.02
      links: [base_link, leg_left_1_link, leg_left_2_link, leg_left_3_link, leg_left_4_link,
              leg_left_5_link, leg_left_6_link, leg_right_1_link, leg_right_2_link,
              leg_right_3_link, leg_right_4_link, leg_right_5_link, leg_right_6_link]
init_info: {type: stationary}
solver:                          # plan_walk picks the back end (sqp or ipopt)
  type: sqp
  qp: osqp
  qp_options: {osqp: {eps_abs: 1.0e-4, eps_rel: 1.0e-4}}   # loose ADMM tolerances (warm-started)
  # Ipopt, exact Hessian: adaptive barrier (11 iterations per swing instead of 16); optimal to
  # 1e-4 (the cost is a smoothness term), feasible to 1e-6 (feet, COM and start constraints);
  # the repeated link poses merged (built once, solved for every step)
  ipopt: {mu_strategy: adaptive, tol: 1.0e-4, constr_viol_tol: 1.0e-6, common_subexpressions: true}
