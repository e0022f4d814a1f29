"""``--teleop.type=panda_ros2_leader``: absolute joint targets from a leader arm's ROS 2 topic.

Light to import (registration only); the teleoperator is :class:`lerobot_grasp.deploy.leader.PandaRos2Leader`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.teleoperators.config import TeleoperatorConfig

LEADER_MSG_TYPES = ("sensor_msgs/msg/JointState", "trajectory_msgs/msg/JointTrajectory", "std_msgs/msg/Float64MultiArray")


@TeleoperatorConfig.register_subclass("panda_ros2_leader")
@dataclass(kw_only=True)
class PandaRos2LeaderConfig(TeleoperatorConfig):
    """A leader arm (GELLO, a second Panda in gravity compensation, a joint-space teleop node) that
    publishes joint positions; its values are ``--robot.type=panda_ros2``'s actions."""

    #: The leader's joint-position topic and its type (one of ``LEADER_MSG_TYPES``).
    topic: str = "/leader/joint_states"
    msg_type: str = "sensor_msgs/msg/JointState"
    #: The leader's 7 arm joint names, in Panda order (JointState / JointTrajectory are read by name).
    joint_names: list[str] = field(default_factory=lambda: [f"panda_joint{i}" for i in range(1, 8)])
    #: The leader's gripper joint in the same message (JointState only), or none: ``gripper_default``.
    gripper_joint: str | None = "panda_finger_joint1"
    #: Leader gripper value -> the follower's opening per finger [m] (e.g. 0.04 for a 0..1 trigger).
    gripper_scale: float = 1.0
    gripper_default: float = 0.04
    #: Units of the leader's joint values.
    angle_unit: str = "rad"
    #: ROS QoS profile of the topic (``sensor_data`` for best-effort drivers).
    qos: str = "default"
    #: DDS: domain (default ``$ROS_DOMAIN_ID``), loopback only, or one network interface.
    domain_id: int | None = None
    loopback: bool = False
    dds_interface: str | None = None
    #: connect() waits this long for the first leader sample.
    connect_timeout_s: float = 10.0
    #: No new leader sample for this long: hold the last target and say so (once per outage).
    stale_s: float = 0.25

    def __post_init__(self) -> None:
        from lerobot_grasp.deploy.config import QOS_PROFILES, normalize_type_name

        self.msg_type = normalize_type_name(self.msg_type)
        problems = []
        if self.msg_type not in LEADER_MSG_TYPES:
            problems.append(f"msg_type must be one of {LEADER_MSG_TYPES}, got {self.msg_type!r}")
        if not self.topic.startswith("/"):
            problems.append(f"topic names are absolute ROS 2 names, got {self.topic!r}")
        if len(self.joint_names) != 7:
            problems.append(f"joint_names needs the 7 arm joints in Panda order, got {len(self.joint_names)}")
        if self.angle_unit not in ("rad", "deg"):
            problems.append(f"angle_unit must be rad or deg, got {self.angle_unit!r}")
        if self.qos not in QOS_PROFILES:
            problems.append(f"qos must be one of {QOS_PROFILES}, got {self.qos!r}")
        if self.gripper_joint and self.msg_type != "sensor_msgs/msg/JointState":
            problems.append("gripper_joint is read from a JointState only: set --teleop.gripper_joint= (empty) for this msg_type")
        if not (self.stale_s > 0 and self.connect_timeout_s > 0):
            problems.append("stale_s and connect_timeout_s must be > 0")
        if problems:
            raise ValueError("--teleop.type=panda_ros2_leader: " + "; ".join(problems))
