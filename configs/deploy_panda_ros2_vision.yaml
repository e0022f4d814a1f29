# Adapter config for the camera-only student (policies/grasp_cube_vision): no object pose topic --
# the policy sees the cube through the front and wrist cameras (sensor_msgs/Image rgb8 or
# CompressedImage jpeg/png, resized to the policy's image size) plus the arm's joint states.
#   lerobot-grasp-deploy --policy.path=EXPORT --adapter.config=configs/deploy_panda_ros2_vision.yaml --source=dds
robot:
  joint_names: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7]
  finger_joint_names: [panda_finger_joint1, panda_finger_joint2]   # opening per finger, 0..0.04 m
  base_frame: panda_link0
joint_states: {topic: /joint_states, type: sensor_msgs/msg/JointState, qos: sensor_data, max_age_s: 0.1}
object_pose: null        # a camera policy reads no cube pose
cameras:
  front: {topic: /camera/front/image_raw, type: sensor_msgs/msg/Image, qos: sensor_data, max_age_s: 0.1}
  wrist: {topic: /camera/wrist/image_raw, type: sensor_msgs/msg/Image, qos: sensor_data, max_age_s: 0.1}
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
