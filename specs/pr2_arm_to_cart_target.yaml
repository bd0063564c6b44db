# The TrajOpt tutorial's "move arm to pose target" (python_examples/arm_to_cart_target.py),
# without the table. The right gripper's tool frame must reach a pose at the last waypoint; the
# initial trajectory is a straight line to a numerical IK solution, itself found by solving a
# one-timestep casplan problem (pose constraint, small pull toward the start).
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
  - type: pose
    name: gripper_goal
    params:
      xyz: [0.6510734, -0.1876736, 0.4910619]
      wxyz: [1, 0, 0, 0]
      link: r_gripper_tool_frame
      timestep: 9
init_info:
  type: ik
  link: r_gripper_tool_frame
  xyz: [0.6510734, -0.1876736, 0.4910619]
  wxyz: [1, 0, 0, 0]
