# The TrajOpt tutorial's arm_to_cart_target.py with its table: the right gripper's tool frame must
# reach a pose at the last waypoint. The initial trajectory is a straight line to a collision-free
# IK solution (a one-timestep casplan problem with the pose constraint and a collision cost).
# The torso is raised to 0.3 m as in pr2_arm_to_joint_target_table.yaml (see the reason there).
robot:
  model: pr2
  joint_values: {torso_lift_joint: 0.3}
  start: [-1.832, -0.332, -1.011, -1.437, -1.1, -2.106, 3.074]
scene:
  obstacles:
    - name: table
      type: box
      size: [1.7, 1.1, 0.02]
      pose: {xyz: [1.1, 0.0, 0.635], wxyz: [1, 0, 0, 0]}
basic_info:
  n_steps: 10
  manip: rightarm
costs:
  - type: joint_vel
    params: {coeffs: [1]}
  - type: collision
    params: {coeffs: [20], dist_pen: [0.025]}
constraints:
  - type: pose
    name: gripper_goal
    params:
      xyz: [0.65, -0.2, 0.75]
      wxyz: [1, 0, 0, 0]
      link: r_gripper_tool_frame
init_info:
  type: ik
  link: r_gripper_tool_frame
  xyz: [0.65, -0.2, 0.75]
  wxyz: [1, 0, 0, 0]
