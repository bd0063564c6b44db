# The TrajOpt tutorial's "move arm to joint target" (python_examples/arm_to_joint_target.py),
# without the table (collision terms come with the collision module).
# PR2 right arm, 10 waypoints, joint-velocity cost, joint-space target, straight-line init.
# Note: example-robot-data's PR2 limits r_wrist_flex_joint to [-2.094, 0]; the tutorial's start
# (-2.106) lies 0.012 rad outside. casplan warns, keeps the start fixed, and keeps every later
# waypoint inside the limits.
robot:
  model: pr2
  start: [-1.832, -0.332, -1.011, -1.437, -1.1, -2.106, 3.074]
basic_info:
  n_steps: 10
  manip: rightarm
  start_fixed: true
costs:
  - type: joint_vel
    params: {coeffs: [1]}
constraints:
  - type: joint
    params: {vals: [0.062, 1.287, 0.1, -1.554, -3.011, -0.268, 2.988]}
init_info:
  type: straight_line
  endpoint: [0.062, 1.287, 0.1, -1.554, -3.011, -0.268, 2.988]
solver:
  type: sqp
  qp: osqp
