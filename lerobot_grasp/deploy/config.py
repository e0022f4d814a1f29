"""The deployment's YAML config (:class:`AdapterConfig`, example ``configs/deploy_panda_ros2.yaml``): schema and loader.

Topics of the observation parts (``joint_states``, ``gripper_states``, ``object_pose``,
``cameras``), the robot's ROS names, units, static transforms, synchronisation tolerances, the
command topics (:class:`CommandConfig`) and the safety layer's limits (:class:`SafetyConfig`).
Unknown keys are refused, so a typo never passes silently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from lerobot_grasp.deploy.ros2_types import normalize_type_name
from lerobot_grasp.envs.robot import NUM_ARM_JOINTS

QOS_PROFILES = ("default", "sensor_data", "reliable", "best_effort", "transient_local")


class AdapterError(ValueError):
    """Bad input from the robot side (names, values, clocks, config): the message says what to do."""


class ClockJumpError(AdapterError):
    pass


@dataclass
class TopicConfig:
    topic: str
    type: str
    #: Older than this (seconds, relative to the observation time) -> stale.
    max_age_s: float = 0.1
    #: ROS QoS profile: default (reliable, keep last 10), sensor_data (best effort, keep last 5),
    #: reliable, best_effort, transient_local (latched, e.g. /tf_static).
    qos: str = "default"

    def __post_init__(self) -> None:
        self.type = normalize_type_name(self.type)
        if not self.topic.startswith("/"):
            raise AdapterError(f"topic names are absolute ROS 2 names, got {self.topic!r} (write '/{self.topic}')")
        if self.qos not in QOS_PROFILES:
            raise AdapterError(f"{self.topic}: qos must be one of {QOS_PROFILES}, got {self.qos!r}")
        if self.max_age_s <= 0:
            raise AdapterError(f"{self.topic}: max_age_s must be > 0, got {self.max_age_s}")


@dataclass
class RobotNames:
    #: ROS joint names of the arm, in the order of the model's joint1..joint7.
    joint_names: list[str] = field(default_factory=lambda: [f"panda_joint{i}" for i in range(1, 8)])
    #: ROS names of the two finger joints (opening per finger, 0..0.04 m).
    finger_joint_names: list[str] = field(default_factory=lambda: ["panda_finger_joint1", "panda_finger_joint2"])
    base_frame: str = "panda_link0"


@dataclass
class CommandConfig:
    arm: TopicConfig = field(
        default_factory=lambda: TopicConfig("/panda_arm_controller/joint_trajectory", "trajectory_msgs/msg/JointTrajectory")
    )
    gripper: TopicConfig = field(
        default_factory=lambda: TopicConfig("/panda_gripper_controller/joint_trajectory", "trajectory_msgs/msg/JointTrajectory")
    )
    #: ``time_from_start`` of the single trajectory point, in control periods (controllers drop
    #: zero-time points; 1-2 periods is the usual choice).
    time_from_start_periods: float = 1.0
    #: Also publish the policy's normalised action (Float64MultiArray) for recording / conversion.
    action_topic: str | None = "/lerobot_grasp/action"


@dataclass
class SafetyConfig:
    #: Keep commanded joints this far inside the published limits [rad].
    joint_margin: float = 0.02
    #: Per-tick command change limit, as a fraction of the published joint velocity limits.
    velocity_scale: float = 1.0
    #: Exponential smoothing of the arm command (0 = none, 0.9 = heavy).
    smoothing: float = 0.0
    #: No fresh observation for this long -> hold position [s].
    watchdog_s: float = 0.1


@dataclass
class AdapterConfig:
    robot: RobotNames = field(default_factory=RobotNames)
    joint_states: TopicConfig = field(default_factory=lambda: TopicConfig("/joint_states", "sensor_msgs/msg/JointState", qos="sensor_data"))
    gripper_states: TopicConfig | None = None
    #: The cube pose (state policies); ``null`` for a camera policy (grasp_vision), which reads none.
    object_pose: TopicConfig | None = field(default_factory=lambda: TopicConfig("/cube_pose", "geometry_msgs/msg/PoseStamped", max_age_s=0.2))
    #: With ``object_pose.type: tf2_msgs/msg/TFMessage``: the transform edge that is the cube pose.
    tf_parent: str | None = None
    tf_child: str | None = None
    cameras: dict[str, TopicConfig] = field(default_factory=dict)
    #: frame -> [x, y, z, qw, qx, qy, qz]: pose of that frame in the robot base frame.
    static_transforms: dict[str, list[float]] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=lambda: {"angle": "rad", "length": "m"})
    slop_s: float = 0.02
    #: A stamp going back more than this, or forward more than ``max_clock_jump_s``, is a clock jump.
    clock_tolerance_s: float = 0.005
    max_clock_jump_s: float = 2.0
    commands: CommandConfig = field(default_factory=CommandConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    #: ROS domain for DDS (None: $ROS_DOMAIN_ID or 0).
    domain_id: int | None = None

    def __post_init__(self) -> None:
        if len(self.robot.joint_names) != NUM_ARM_JOINTS or len(set(self.robot.joint_names)) != NUM_ARM_JOINTS:
            raise AdapterError(f"robot.joint_names must be 7 distinct names, got {self.robot.joint_names}")
        if len(self.robot.finger_joint_names) != 2:
            raise AdapterError(f"robot.finger_joint_names must be 2 names, got {self.robot.finger_joint_names}")
        if self.units.get("angle", "rad") not in ("rad", "deg") or self.units.get("length", "m") not in ("m", "mm"):
            raise AdapterError(f"units: angle must be rad|deg and length m|mm, got {self.units}")
        if self.joint_states.type != "sensor_msgs/msg/JointState":
            raise AdapterError(f"joint_states must be sensor_msgs/msg/JointState, got {self.joint_states.type}")
        if self.object_pose is None:
            pass
        elif self.object_pose.type == "tf2_msgs/msg/TFMessage":
            if not (self.tf_parent and self.tf_child):
                raise AdapterError("object_pose from TF needs tf_parent and tf_child (the frame names of the edge)")
        elif self.object_pose.type != "geometry_msgs/msg/PoseStamped":
            raise AdapterError(
                f"object_pose.type must be geometry_msgs/msg/PoseStamped or tf2_msgs/msg/TFMessage, got {self.object_pose.type}"
            )
        for name, cam in self.cameras.items():
            if cam.type not in ("sensor_msgs/msg/CompressedImage", "sensor_msgs/msg/Image"):
                raise AdapterError(f"camera {name}: type must be sensor_msgs/msg/CompressedImage or Image, got {cam.type}")
        for frame, tf in self.static_transforms.items():
            if len(tf) != 7:
                raise AdapterError(f"static_transforms.{frame} must be [x, y, z, qw, qx, qy, qz], got {tf}")
        if self.slop_s < 0:
            raise AdapterError(f"slop_s must be >= 0, got {self.slop_s}")

    @property
    def angle_scale(self) -> float:
        return math.pi / 180.0 if self.units.get("angle", "rad") == "deg" else 1.0

    @property
    def length_scale(self) -> float:
        return 1e-3 if self.units.get("length", "m") == "mm" else 1.0

    def input_topics(self) -> dict[str, TopicConfig]:
        """Observation part -> topic config, for every topic the adapter reads."""
        out = {"joint_states": self.joint_states}
        if self.object_pose is not None:
            out["object_pose"] = self.object_pose
        if self.gripper_states is not None:
            out["gripper_states"] = self.gripper_states
        out.update({f"camera.{k}": v for k, v in self.cameras.items()})
        return out

    # ------------------------------------------------------------------ YAML
    @classmethod
    def from_yaml(cls, path: str | Path) -> "AdapterConfig":
        import yaml

        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"adapter config {path} does not exist")
        raw = yaml.safe_load(path.read_text()) or {}
        if not isinstance(raw, dict):
            raise AdapterError(f"{path}: expected a YAML mapping at the top level")
        try:
            return cls.from_dict(raw)
        except (TypeError, KeyError) as exc:
            raise AdapterError(f"{path}: {exc}") from exc

    @classmethod
    def from_dict(cls, raw: dict) -> "AdapterConfig":
        return _build(cls, raw, "adapter")


def _build(cls, raw: Any, where: str):
    """Dataclass from a nested dict, refusing unknown keys (typos must not pass silently)."""
    if not isinstance(raw, dict):
        raise AdapterError(f"{where}: expected a mapping, got {raw!r}")
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(raw) - set(known))
    if unknown:
        raise AdapterError(f"{where}: unknown key(s) {unknown}; known: {sorted(known)}")
    kwargs = {}
    nested = {"robot": RobotNames, "commands": CommandConfig, "safety": SafetyConfig}
    topic_fields = {"joint_states", "gripper_states", "object_pose", "arm", "gripper"}
    for k, v in raw.items():
        if k in nested and cls in (AdapterConfig,):
            kwargs[k] = _build(nested[k], v, f"{where}.{k}")
        elif k in topic_fields:
            kwargs[k] = _build(TopicConfig, v, f"{where}.{k}") if v is not None else None
        elif k == "cameras":
            kwargs[k] = {name: _build(TopicConfig, c, f"{where}.cameras.{name}") for name, c in (v or {}).items()}
        else:
            kwargs[k] = v
    return cls(**kwargs)
