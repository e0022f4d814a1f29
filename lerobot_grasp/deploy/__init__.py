"""Deployment: exported policies driving a Franka Panda over ROS 2 (live DDS, rclpy or MCAP files).

export.py (TorchScript / ONNX) -> adapter.py (ROS 2 streams -> the trained observation, GraspCube
only; with config.py: the YAML, sync.py: buffers and staleness, kinematics.py, images.py) ->
runner.py (policy loop) -> commands.py + safety.py (JointTrajectory out) ; bridge.py (sim-as-robot
over DDS), convert.py (MCAP -> LeRobotDataset), robot.py (a LeRobot ``Robot``).  See docs/DEPLOY.md.
"""
