# The TrajOpt tutorial's arm_to_joint_target.py with its table (TrajOpt's data/table.xml: a slab
# 1.7 x 1.1 x 0.02 m centred 1.1 m in front of the robot, top at z = 0.645), collision cost
# coeff 20, margin 0.025 m, continuous (swept) collision as the original's default.
#
# Why the torso is raised: the original ran on OpenRAVE's PR2, whose geometry differs from
# example-robot-data's. With these convex-hull collision meshes and the torso at 0, the
# tutorial's joint target puts r_elbow_flex_link about 9 cm inside base_link's hull (a target in
# collision: no trajectory can be safe). With torso_lift_joint at 0.3 m the target is
# collision-free (about 9 mm from the table) and the start is about 12 cm clear.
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
  start_fixed: true
costs:
  - type: joint_vel
    params: {coeffs: [1]}
  - type: collision
    params: {coeffs: [20], dist_pen: [0.025]}
constraints:
  - type: joint
    params: {vals: [0.062, 1.287, 0.1, -1.554, -3.011, -0.268, 2.988]}
init_info:
  type: straight_line
  endpoint: [0.062, 1.287, 0.1, -1.554, -3.011, -0.268, 2.988]
