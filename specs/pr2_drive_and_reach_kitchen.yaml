# The trajoptpy tutorial's drive-and-reach (kinect_drive_and_reach.py) in TrajOpt's kitchen: the
# PR2 stands across the kitchen beside the table and drives to the counter, reaching a pose above
# it with its right gripper: 11 DOF (right arm 7 + torso + planar base x, y, yaw) in one
# trajectory. The collision cost sweeps every link between waypoints, the base included; the
# start of the ik init is the endpoint of casplan.ik (random restarts with the tutorial's base
# trick). joint_vel weighs a metre of base travel like a radian of a joint (coefficient 1 each):
# with coeffs [1] a 2.5 m drive costs as much as turning one joint 2.5 rad.
robot:
  model: pr2
  joint_values:      # the left arm folded at the side (the tutorial's right-arm start, mirrored)
    # the head camera (casplan bench geometry) sees the counter, the cabinet above it down to
    # its bottom (1.2 m: the upper arm passes under it while reaching) and the table beside
    # the path: 0.3 rad down puts the image's top edge 7° above the horizon, the cabinet's
    # bottom 4.5° below it
    head_pan_joint: 0.15
    head_tilt_joint: 0.3
    l_shoulder_pan_joint: 1.832
    l_shoulder_lift_joint: -0.332
    l_upper_arm_roll_joint: 1.011
    l_elbow_flex_joint: -1.437
    l_forearm_roll_joint: 1.1
    l_wrist_flex_joint: -1.9
    l_wrist_roll_joint: -3.074
  # the right arm folded at the side, torso down, base across the kitchen facing the counter
  start: [-1.832, -0.332, -1.011, -1.437, -1.1, -1.9, 3.074, 0.2, 3.5, 1.6, 3.1416]
scene: {file: kitchen}
basic_info:
  n_steps: 24
  manip: rightarm+torso+base
costs:
  - type: joint_vel
    params: {coeffs: [1]}
  - type: collision
    params: {coeffs: [20], dist_pen: [0.05]}
constraints:
  - type: pose
    name: reach
    params:
      xyz: [0.4, 1.0, 0.9]
      wxyz: [0, 0, 0, 1]
      link: r_gripper_tool_frame
init_info:
  type: ik
  # when the straight drive ends against the table's edge, start again along sampled paths
  # (RRT-Connect over base, torso and arm; see casplan.sampling)
  sampled_paths: 3
  sampled_path_time: 3.0
  link: r_gripper_tool_frame
  xyz: [0.4, 1.0, 0.9]
  wxyz: [0, 0, 0, 1]
