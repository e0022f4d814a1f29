"""``--robot.type=panda_ros2``: the config of the ROS 2-connected Franka Panda (LeRobot ``Robot``).

Light to import (registration only); the robot itself is :mod:`lerobot_grasp.deploy.robot`, found
by LeRobot's ``make_device_from_device_class`` (``PandaRos2Config`` -> ``PandaRos2`` in ``robot``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.robots.config import RobotConfig


@RobotConfig.register_subclass("panda_ros2")
@dataclass(kw_only=True)
class PandaRos2Config(RobotConfig):
    #: Adapter YAML: topics, joint names, frames, units, commands, safety (docs/DEPLOY.md).
    adapter_config: str = "configs/deploy_panda_ros2.yaml"
    #: dds (Cyclone DDS, no ROS install) | rclpy (a sourced ROS 2 install).
    source: str = "dds"
    loopback: bool = False
    dds_interface: str | None = None  # DDS on this one network interface (name or address; docs/DEPLOY.md)
    #: Control rate at which lerobot-record calls send_action (sets the per-call velocity limit).
    fps: float = 25.0
    #: How long get_observation waits for fresh, synchronised data before failing.
    observation_timeout_s: float = 1.0
    connect_timeout_s: float = 10.0
    #: Image size of the adapter's cameras in observations (H, W).
    image_size: tuple[int, int] = (128, 128)
    #: LeRobot cameras are not used: images come from ROS topics (``cameras`` in the adapter YAML).
    cameras: dict = field(default_factory=dict)
