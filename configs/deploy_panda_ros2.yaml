# lerobot-grasp-deploy adapter config: ROS 2 topics -> the GraspCube policy's observation.
# Every key is optional (these are the defaults); unknown keys are refused. See docs/DEPLOY.md.
robot:
  # ROS joint names, in the order of the model's joint1..joint7 (matched by name, never by position).
  joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
  finger_joint_names: [panda_finger_joint1, panda_finger_joint2]   # opening per finger, 0..0.04 m
  base_frame: panda_link0
joint_states: {topic: /joint_states, type: sensor_msgs/msg/JointState, qos: sensor_data, max_age_s: 0.1}
# gripper_states: {topic: /franka_gripper/joint_states, type: sensor_msgs/msg/JointState, max_age_s: 0.2}
object_pose: {topic: /cube_pose, type: geometry_msgs/msg/PoseStamped, qos: default, max_age_s: 0.2}
# From TF instead:   object_pose: {topic: /tf, type: tf2_msgs/msg/TFMessage}   tf_parent: panda_link0   tf_child: cube
# cameras:
#   front: {topic: /camera/front/image_raw/compressed, type: sensor_msgs/msg/CompressedImage, max_age_s: 0.1}
# Poses given in another frame: that frame's pose in the base frame, [x, y, z, qw, qx, qy, qz].
static_transforms: {}
units: {angle: rad, length: m}
slop_s: 0.02
commands:
  arm: {topic: /panda_arm_controller/joint_trajectory, type: trajectory_msgs/msg/JointTrajectory}
  gripper: {topic: /panda_gripper_controller/joint_trajectory, type: trajectory_msgs/msg/JointTrajectory}
  time_from_start_periods: 1.0
  action_topic: /lerobot_grasp/action
safety:
  joint_margin: 0.02     # rad inside the published limits
  velocity_scale: 1.0    # per-tick change limit, fraction of the published joint velocity limits
  smoothing: 0.0         # exponential smoothing of the arm command (0 = off)
  watchdog_s: 0.1        # no fresh observation for this long -> hold position
