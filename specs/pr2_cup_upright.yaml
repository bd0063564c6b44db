# The tutorial's this_side_up: the right gripper carries a cup from the zero posture (every joint
# at 0, the tool's z axis up) to a position-only target, at most 5 cm per step. The "up" rows —
# the tool's z axis kept vertical — are Python terms added on a builder (README, examples/03).
robot: {model: pr2, start: [0, 0, 0, 0, 0, 0, 0]}
basic_info: {n_steps: 15, manip: rightarm, start_fixed: true}
costs:
  - {type: joint_vel, params: {coeffs: [1]}}
constraints:
  - name: cup_position
    type: pose
    params: {xyz: [0.6, -0.6, 1.0], wxyz: [1, 0, 0, 0], link: r_gripper_tool_frame,
             rot_coeffs: [0, 0, 0], pos_coeffs: [10, 10, 10]}
  - name: cart_vel
    type: cart_vel
    params: {max_displacement: 0.05, first_step: 0, last_step: 14, link: r_gripper_tool_frame}
init_info: {type: ik, link: r_gripper_tool_frame, xyz: [0.6, -0.6, 1.0], wxyz: [1, 0, 0, 0],
            rot_coeffs: [0, 0, 0]}                   # position-only, as the target
