"""Commands back to the robot: joint position targets as ROS 2 messages, to DDS, rclpy or MCAP.

* arm: ``trajectory_msgs/JointTrajectory`` (one point, ``header.stamp = 0`` = start now,
  ``time_from_start`` = ``commands.time_from_start_periods`` control periods; controllers drop
  zero-time points) or ``std_msgs/Float64MultiArray`` (a forward position controller);
* gripper: the same two types over the finger joints (opening per finger, metres);
* ``commands.action_topic``: the policy's normalised action (Float64MultiArray), for recording.

Values are converted back to the robot's units (``units.angle`` / ``units.length``).
:class:`McapSink` is the dry run: the same messages, written to an MCAP file instead of sent.
"""

from __future__ import annotations

import numpy as np

from lerobot_grasp.deploy.config import AdapterConfig, TopicConfig
from lerobot_grasp.deploy.mcap_io import RosMcapWriter
from lerobot_grasp.deploy.ros2_types import (
    Duration,
    Float64MultiArray,
    Header,
    JointTrajectory,
    JointTrajectoryPoint,
    ns_to_stamp,
)

ALLOWED = ("trajectory_msgs/msg/JointTrajectory", "std_msgs/msg/Float64MultiArray")


def _positions_msg(tc: TopicConfig, names: list[str], values: np.ndarray, tfs_ns: int):
    if tc.type == "trajectory_msgs/msg/JointTrajectory":
        return JointTrajectory(
            header=Header(stamp=ns_to_stamp(0)),
            joint_names=list(names),
            points=[JointTrajectoryPoint(positions=[float(v) for v in values], time_from_start=Duration(*divmod(int(tfs_ns), 1_000_000_000)))],
        )
    if tc.type == "std_msgs/msg/Float64MultiArray":
        return Float64MultiArray(data=[float(v) for v in values])
    raise ValueError(f"command topic {tc.topic}: type must be one of {ALLOWED}, got {tc.type}")


def command_messages(cfg: AdapterConfig, arm_q: np.ndarray, finger: float | None, control_dt: float, action=None):
    """``[(topic, ros_type, msg)]`` for one tick's (already safety-filtered) command, arm first.

    ``finger=None`` leaves the gripper command out (it only changes on policy steps).
    """
    c = cfg.commands
    tfs = int(round(c.time_from_start_periods * control_dt * 1e9))
    out = [(c.arm.topic, c.arm.type, _positions_msg(c.arm, cfg.robot.joint_names, np.asarray(arm_q) / cfg.angle_scale, tfs))]
    if finger is not None:
        out.append((c.gripper.topic, c.gripper.type,
                    _positions_msg(c.gripper, cfg.robot.finger_joint_names, np.full(2, finger / cfg.length_scale), tfs)))
    if action is not None and c.action_topic:
        out.append((c.action_topic, "std_msgs/msg/Float64MultiArray", Float64MultiArray(data=[float(v) for v in action])))
    return out


def parse_positions(msg, names: list[str]) -> np.ndarray:
    """Joint positions from a JointTrajectory (first point, reordered by name) or Float64MultiArray."""
    if hasattr(msg, "points"):
        if not msg.points:
            raise ValueError("JointTrajectory without points")
        have = list(msg.joint_names)
        missing = [n for n in names if n not in have]
        if missing:
            raise ValueError(f"JointTrajectory lacks joint(s) {missing} (has {have})")
        pos = np.asarray(msg.points[0].positions, dtype=float)
        return pos[[have.index(n) for n in names]]
    data = np.asarray(msg.data, dtype=float)
    if data.shape != (len(names),):
        raise ValueError(f"Float64MultiArray has {data.size} values, expected {len(names)}")
    return data


class DdsSink:
    def __init__(self, cfg: AdapterConfig, dp) -> None:
        from cyclonedds.pub import DataWriter

        from lerobot_grasp.deploy.sources import dds_topic, ros_qos

        self.writers = {}
        specs = [cfg.commands.arm, cfg.commands.gripper]
        if cfg.commands.action_topic:
            specs.append(TopicConfig(cfg.commands.action_topic, "std_msgs/msg/Float64MultiArray"))
        for tc in specs:
            self.writers[tc.topic] = DataWriter(dp, dds_topic(dp, tc.topic, tc.type), qos=ros_qos(tc.qos, tc.type))

    def send(self, messages, stamp_ns: int) -> None:
        for topic, _type, msg in messages:
            self.writers[topic].write(msg)

    def close(self) -> None:
        self.writers.clear()


class McapSink:
    """Dry run: commands go to an MCAP file (atomic: it appears when closed)."""

    def __init__(self, path) -> None:
        self.writer = RosMcapWriter(path)

    def send(self, messages, stamp_ns: int) -> None:
        for topic, rtype, msg in messages:
            self.writer.write(topic, rtype, msg, stamp_ns)

    def close(self) -> None:
        self.writer.close()


class RclpySink:
    """Publishes the same commands through rclpy (a sourced ROS 2 install)."""

    def __init__(self, cfg: AdapterConfig, node) -> None:
        from lerobot_grasp.deploy.sources import _ros_msg_class

        self.node = node
        self.pubs = {}
        specs = [cfg.commands.arm, cfg.commands.gripper]
        if cfg.commands.action_topic:
            specs.append(TopicConfig(cfg.commands.action_topic, "std_msgs/msg/Float64MultiArray"))
        for tc in specs:
            self.pubs[tc.topic] = node.create_publisher(_ros_msg_class(tc.type), tc.topic, 10)

    def send(self, messages, stamp_ns: int) -> None:
        from lerobot_grasp.deploy.ros2_types import to_dict

        for topic, _type, msg in messages:
            pub = self.pubs[topic]
            ros_msg = pub.msg_type()
            _fill(ros_msg, to_dict(msg))
            pub.publish(ros_msg)

    def close(self) -> None:
        for pub in self.pubs.values():
            self.node.destroy_publisher(pub)
        self.pubs.clear()


def _fill(ros_msg, d: dict) -> None:
    """Copy a plain-dict message into an rclpy message (nested messages and lists of them)."""
    for k, v in d.items():
        cur = getattr(ros_msg, k)
        if isinstance(v, dict):
            _fill(cur, v)
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            # Element type from the field's declared type, e.g. "sequence<trajectory_msgs/JointTrajectoryPoint>".
            import importlib

            decl = ros_msg.get_fields_and_field_types()[k]
            pkg, name = decl[decl.index("<") + 1 : decl.rindex(">")].split("/")
            cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
            items = []
            for e in v:
                item = cls()
                _fill(item, e)
                items.append(item)
            setattr(ros_msg, k, items)
        else:
            setattr(ros_msg, k, v)
