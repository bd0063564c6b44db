# Talos shifts its weight from both feet onto one: a phase of casplan.humanoid.plan_walk.
#
# Built once and re-solved with new term parameters for every step of a walk (no recompile):
#   start        the first waypoint (18 values: the floating base and the legs)
#   left_sole    (x, y, yaw) of the left sole on the ground, held at t = 1 … 4
#   right_sole   (x, y, yaw) of the right sole, held at t = 1 … 4
#   support      both feet's support polygon (zmp polygon parameter) at t = 1 … 3
#   next_support the next stance foot's polygon: the COM is over it at t = 4
# The defaults are Talos at half-sitting with both soles on the ground, shifting onto the right
# foot (this file alone: casplan solve specs/talos_shift_weight.yaml).
robot:
  model: talos
  named_state: half_sitting
  place_on_ground: [left_sole_link, right_sole_link]
basic_info: {n_steps: 5, manip: floating_base+all_legs, start_fixed: false}
costs:
  - {type: joint_vel, params: {coeffs: [1]}}
constraints:
  - {type: joint, name: start, params: {timestep: 0, parameter: start}}
  - {type: sole_pose, name: left sole, params: {link: left_sole_link, parameter: left_sole,
                                                timestep: [1, 2, 3, 4]}}
  - {type: sole_pose, name: right sole, params: {link: right_sole_link, parameter: right_sole,
                                                 timestep: [1, 2, 3, 4]}}
  - {type: zmp, name: support, params: {planted_links: [left_sole_link, right_sole_link],
                                        parameter: support, timestep: [1, 2, 3], margin: 0.02}}
  - {type: zmp, name: next support, params: {planted_links: [right_sole_link],
                                             parameter: next_support, timestep: 4, margin: 0.02}}
  - type: collision
    name: self-collision
    params:
      coeffs: [1]
      dist_pen: [0.005]          # the legs are 11.9 mm apart at half-sitting: margins < 1 cm
      continuous: false          # self pairs are checked at the waypoints either way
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
  params: {trust_box_size: 0.3}  # the weight shift moves the pelvis ~9 cm: fewer trust steps
