"""ROS 2 streams -> the exact observation the policy was trained on.

A YAML file (:class:`AdapterConfig`, example ``configs/deploy_panda_ros2.yaml``) maps topics to
observation parts:

* ``joint_states`` (``sensor_msgs/JointState``): arm joint positions and velocities, matched by
  *name* (``robot.joint_names``, in the order of the model's joint1..joint7), and the finger
  positions (``robot.finger_joint_names``) unless ``gripper_states`` names another topic;
* ``object_pose``: the cube pose, ``geometry_msgs/PoseStamped`` or a ``tf2_msgs/TFMessage``
  edge (``tf_parent`` -> ``tf_child``), in the robot base frame or in a frame listed in
  ``static_transforms``;
* optional ``cameras`` (``sensor_msgs/CompressedImage`` or ``sensor_msgs/Image``).

Units (``units.angle: rad|deg``, ``units.length: m|mm``) are converted to the env's (radians,
metres).  Fingertip and TCP positions come from the MuJoCo model's kinematics through the same
:class:`~lerobot_grasp.envs.robot.PandaController` the env uses, and ``environment_state`` from the
env's :func:`~lerobot_grasp.envs.tasks.grasp_cube.object_observation`: the adapter cannot drift
from the simulator's observation.

Synchronisation: an observation is built at the stamp ``t`` of a ``joint_states`` message (the
trigger).  Each other topic contributes its message closest to ``t`` within ``sync.slop_s``;
failing that, its latest message older than ``t`` provided ``t - stamp <= max_age_s`` (a slower
sensor is held).  A topic with no such message is *stale*: no observation (the runner's watchdog
holds the robot).  Stamps are ``header.stamp``; a zero stamp falls back to the receive time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_grasp.deploy.ros2_types import normalize_type_name, stamp_to_ns
from lerobot_grasp.envs.engine import BatchedSim
from lerobot_grasp.envs.robot import NUM_ARM_JOINTS, PandaController, mat_to_quat, robot_state_dim
from lerobot_grasp.envs.scene import FINGER_RANGE, JOINT_LOWER, JOINT_UPPER, SceneSpec, build_model
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeTask, object_observation

QOS_PROFILES = ("default", "sensor_data", "reliable", "best_effort", "transient_local")
ENV_STATE_DIM = GraspCubeTask.env_state_dim


class AdapterError(ValueError):
    """Bad input from the robot side (names, values, clocks, config): the message says what to do."""


class ClockJumpError(AdapterError):
    pass


# ----------------------------------------------------------------------------- configuration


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
    object_pose: TopicConfig = field(default_factory=lambda: TopicConfig("/cube_pose", "geometry_msgs/msg/PoseStamped", max_age_s=0.2))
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
        if self.object_pose.type == "tf2_msgs/msg/TFMessage":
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
        out = {"joint_states": self.joint_states, "object_pose": self.object_pose}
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
        elif k in topic_fields and v is not None:
            kwargs[k] = _build(TopicConfig, v, f"{where}.{k}")
        elif k == "cameras":
            kwargs[k] = {name: _build(TopicConfig, c, f"{where}.cameras.{name}") for name, c in (v or {}).items()}
        else:
            kwargs[k] = v
    return cls(**kwargs)


# ----------------------------------------------------------------------------- kinematics


class RobotKinematics:
    """The MuJoCo model of the arm (no objects) behind a PandaController, set from measured joints.

    ``observe`` returns ``agent_pos`` exactly as the env computes it; the runner also drives
    ``controller.apply`` on it to turn end-effector actions into joint targets as the env does.
    """

    def __init__(self, action_mode: str, control_dt: float) -> None:
        self.model = build_model(SceneSpec(objects=[]))
        self.sim = BatchedSim(self.model, num_envs=1, frame_skip=1, num_threads=1)
        self.controller = PandaController(self.sim, action_mode=action_mode, control_dt=control_dt)

    def set_state(self, q: np.ndarray, dq: np.ndarray, fingers: np.ndarray) -> None:
        c, sim = self.controller, self.sim
        sim.qpos[0, c.arm_qadr] = q
        sim.qvel[0, c.arm_dadr] = dq
        sim.qpos[0, c.finger_qadr] = fingers
        sim.qvel[0, c.finger_dadr] = 0.0
        sim.forward()

    def reset_controller(self, q: np.ndarray, fingers: np.ndarray) -> None:
        """Start a control episode from the measured state (targets = where the robot is)."""
        c = self.controller
        ids = np.array([0])
        c.hold(ids, q[None], np.array([float(np.mean(fingers))]))
        c.yaw_target[0] = self.hand_yaw()
        c.last_action[0] = c.rest_action(q[None], np.array([np.mean(fingers)]))[0]

    def hand_yaw(self) -> float:
        """Hand yaw about the base z axis relative to the home orientation (``ee_delta_pos_yaw``)."""
        rel = self.controller.tcp_mat()[0] @ self.controller.home_rot.T
        return float(math.atan2(rel[1, 0], rel[0, 0]))

    def close(self) -> None:
        self.sim.close()


# ----------------------------------------------------------------------------- the adapter


@dataclass
class Stamped:
    stamp_ns: int
    recv_ns: int
    msg: Any


@dataclass
class Observation:
    stamp_ns: int
    state: np.ndarray  # agent_pos
    env_state: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    fingers: np.ndarray
    images: dict[str, np.ndarray] = field(default_factory=dict)


class ObservationAdapter:
    """Feed decoded messages with :meth:`push`; build observations with :meth:`observation`."""

    BUFFER = 50

    def __init__(self, cfg: AdapterConfig, action_mode: str, control_dt: float = 0.04, image_size=None) -> None:
        self.cfg = cfg
        self.action_mode = action_mode
        self.kin = RobotKinematics(action_mode, control_dt)
        self.image_size = image_size
        self.topics = cfg.input_topics()
        self.by_topic: dict[str, list[str]] = {}
        for part, tc in self.topics.items():
            self.by_topic.setdefault(tc.topic, []).append(part)
        self.buffers: dict[str, deque] = {part: deque(maxlen=self.BUFFER) for part in self.topics}
        self.last_stamp: dict[str, int] = {}
        self.counts = {part: 0 for part in self.topics}
        self._static = {f: _pose_matrix(np.array(v, dtype=float)) for f, v in cfg.static_transforms.items()}

    # ------------------------------------------------------------------ policy check
    def check_policy(self, input_features: dict[str, tuple], action_dim: int) -> None:
        """Refuse a policy whose inputs this adapter cannot produce (names and shapes)."""
        want = {
            "observation.state": (robot_state_dim(self.action_mode),),
            "observation.environment_state": (ENV_STATE_DIM,),
        }
        for name in self.cfg.cameras:
            want[f"observation.images.{name}"] = None
        problems = []
        for key, shape in input_features.items():
            if key not in want:
                problems.append(f"the policy needs {key!r} {tuple(shape)}, which this adapter config does not provide")
            elif want[key] is not None and tuple(shape) != want[key]:
                problems.append(f"{key}: the policy expects shape {tuple(shape)}, the adapter builds {want[key]} (action_mode={self.action_mode})")
        from lerobot_grasp.envs.robot import action_dim as mode_dim

        if action_dim != mode_dim(self.action_mode):
            problems.append(f"the policy outputs {action_dim} actions; action_mode {self.action_mode!r} takes {mode_dim(self.action_mode)}")
        if problems:
            raise AdapterError("policy and adapter config do not match:\n  " + "\n  ".join(problems))

    # ------------------------------------------------------------------ input
    def push(self, topic: str, msg: Any, recv_ns: int) -> None:
        """Add one decoded message (any source: rosbags, mcap_ros2, cyclonedds)."""
        for part in self.by_topic.get(topic, ()):
            if self.topics[part].type == "tf2_msgs/msg/TFMessage":
                msg = self._tf_edge(msg)
                if msg is None:  # a TF message without the configured edge
                    continue
            stamp = _msg_stamp(msg, recv_ns)
            last = self.last_stamp.get(part)
            if last is not None:
                back = (last - stamp) / 1e9
                fwd = (stamp - last) / 1e9
                if back > self.cfg.clock_tolerance_s or fwd > self.cfg.max_clock_jump_s:
                    self.reset()
                    raise ClockJumpError(
                        f"clock jump on {topic}: stamp went {'back' if back > 0 else 'forward'} by "
                        f"{max(back, fwd):.3f} s (tolerance {self.cfg.clock_tolerance_s} s back, "
                        f"{self.cfg.max_clock_jump_s} s forward). Buffers were cleared; if the source "
                        "restarted or loops, this is expected once; otherwise check the robot's clock "
                        "(use_sim_time?)."
                    )
            self.last_stamp[part] = stamp
            self.buffers[part].append(Stamped(stamp, recv_ns, msg))
            self.counts[part] += 1

    def reset(self) -> None:
        for b in self.buffers.values():
            b.clear()
        self.last_stamp.clear()

    def _tf_edge(self, msg):
        for tr in msg.transforms:
            if tr.header.frame_id.lstrip("/") == self.cfg.tf_parent.lstrip("/") and tr.child_frame_id.lstrip("/") == self.cfg.tf_child.lstrip("/"):
                return tr
        return None

    # ------------------------------------------------------------------ matching
    def _match(self, part: str, t_ns: int) -> Stamped | None:
        buf = self.buffers[part]
        if not buf:
            return None
        slop = int(self.cfg.slop_s * 1e9)
        best = None
        for s in buf:
            d = abs(s.stamp_ns - t_ns)
            if d <= slop and (best is None or d < abs(best.stamp_ns - t_ns)):
                best = s
        if best is not None:
            return best
        older = [s for s in buf if s.stamp_ns <= t_ns]
        if older:
            s = max(older, key=lambda s: s.stamp_ns)
            if t_ns - s.stamp_ns <= int(self.topics[part].max_age_s * 1e9):
                return s
        return None

    def stale_topics(self, now_ns: int | None = None) -> list[str]:
        """Topics with no usable message for the latest joint state (or for ``now_ns``)."""
        trig = self.buffers["joint_states"]
        if not trig:
            return [self.topics["joint_states"].topic] + [tc.topic for p, tc in self.topics.items() if p != "joint_states" and not self.buffers[p]]
        t = trig[-1].stamp_ns
        out = []
        if now_ns is not None and (now_ns - t) > self.topics["joint_states"].max_age_s * 1e9:
            out.append(self.topics["joint_states"].topic)
        out += [tc.topic for p, tc in self.topics.items() if p != "joint_states" and self._match(p, t) is None]
        return out

    # ------------------------------------------------------------------ the observation
    def latest_trigger(self) -> Stamped | None:
        b = self.buffers["joint_states"]
        return b[-1] if b else None

    def observation(self, trigger: Stamped | None = None, with_images: bool = True) -> Observation | None:
        """The observation at the newest joint state (or ``trigger``); None while a topic is stale.

        Raises :class:`AdapterError` on bad content (missing joint names, NaN, unknown frames).
        """
        trigger = trigger or self.latest_trigger()
        if trigger is None:
            return None
        t = trigger.stamp_ns
        parts = {}
        for part in self.topics:
            if part == "joint_states":
                continue
            if part.startswith("camera.") and not with_images:
                continue
            m = self._match(part, t)
            if m is None:
                return None
            parts[part] = m
        cfg = self.cfg
        js = trigger.msg
        q = self._joints(js, cfg.robot.joint_names, "position", cfg.joint_states.topic, cfg.angle_scale)
        dq = self._joints(js, cfg.robot.joint_names, "velocity", cfg.joint_states.topic, cfg.angle_scale)
        gmsg = parts["gripper_states"].msg if "gripper_states" in parts else js
        gtopic = cfg.gripper_states.topic if cfg.gripper_states else cfg.joint_states.topic
        fingers = self._joints(gmsg, cfg.robot.finger_joint_names, "position", gtopic, cfg.length_scale)
        bad = np.flatnonzero((q < JOINT_LOWER - 0.1) | (q > JOINT_UPPER + 0.1))
        if bad.size:
            raise AdapterError(
                f"{cfg.joint_states.topic}: joint(s) {[cfg.robot.joint_names[i] for i in bad]} at "
                f"{q[bad].round(3).tolist()} rad are outside the Panda's limits: wrong units "
                f"(units.angle is {cfg.units.get('angle', 'rad')!r}) or wrong joint_names order?"
            )
        if np.any(fingers < FINGER_RANGE[0] - 0.01) or np.any(fingers > FINGER_RANGE[1] + 0.01):
            raise AdapterError(
                f"{gtopic}: finger positions {fingers.round(4).tolist()} m are outside 0..0.04 m per finger "
                f"(units.length is {cfg.units.get('length', 'm')!r}; the adapter expects each finger's opening)"
            )
        pos, quat = self._object_pose(parts["object_pose"].msg)
        self.kin.set_state(q, dq, fingers)
        state = self.kin.controller.observe()[0].copy()
        env_state = object_observation(pos[None], quat[None], self.kin.controller.tcp_pos())[0]
        images = {}
        if with_images:
            for name in cfg.cameras:
                images[name] = decode_image(parts[f"camera.{name}"].msg, self.image_size, cfg.cameras[name].topic)
        return Observation(t, state, env_state, q, dq, fingers, images)

    def measured_q(self, trigger: Stamped) -> np.ndarray | None:
        """Arm joint positions of ``trigger`` if every non-camera topic is fresh, else None."""
        for part in self.topics:
            if part != "joint_states" and not part.startswith("camera.") and self._match(part, trigger.stamp_ns) is None:
                return None
        cfg = self.cfg
        return self._joints(trigger.msg, cfg.robot.joint_names, "position", cfg.joint_states.topic, cfg.angle_scale)

    def _joints(self, msg, names: list[str], attr: str, topic: str, scale: float) -> np.ndarray:
        have = list(msg.name)
        missing = [n for n in names if n not in have]
        if missing:
            raise AdapterError(
                f"{topic}: joint(s) {missing} not in the message (it has {have}). Set robot.joint_names / "
                "robot.finger_joint_names in the adapter config to the robot's names."
            )
        values = np.asarray(getattr(msg, attr), dtype=float)
        if len(values) != len(have):
            raise AdapterError(f"{topic}: {len(have)} names but {len(values)} {attr} values; the publisher must fill {attr}")
        out = values[[have.index(n) for n in names]] * scale
        if not np.all(np.isfinite(out)):
            bad = [n for n, v in zip(names, out) if not np.isfinite(v)]
            raise AdapterError(f"{topic}: {attr} of {bad} is NaN or inf")
        return out

    def _object_pose(self, msg) -> tuple[np.ndarray, np.ndarray]:
        cfg = self.cfg
        if hasattr(msg, "pose"):  # PoseStamped
            p, o = msg.pose.position, msg.pose.orientation
            frame = msg.header.frame_id
        else:  # TransformStamped
            p, o = msg.transform.translation, msg.transform.rotation
            frame = msg.header.frame_id
        pos = np.array([p.x, p.y, p.z], dtype=float) * cfg.length_scale
        quat = np.array([o.w, o.x, o.y, o.z], dtype=float)
        topic = cfg.object_pose.topic
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(quat))):
            raise AdapterError(f"{topic}: object pose contains NaN or inf")
        norm = np.linalg.norm(quat)
        if abs(norm - 1.0) > 1e-3:
            raise AdapterError(f"{topic}: object orientation is not a unit quaternion (norm {norm:.4f})")
        quat = quat / norm
        frame = frame.lstrip("/")
        if frame and frame != cfg.robot.base_frame.lstrip("/"):
            if frame not in self._static:
                raise AdapterError(
                    f"{topic}: pose is in frame {frame!r}, not the robot base frame {cfg.robot.base_frame!r}; "
                    f"add static_transforms.{frame}: [x, y, z, qw, qx, qy, qz] (its pose in the base frame)"
                )
            T = self._static[frame] @ _pose_matrix(np.concatenate([pos, quat]))
            pos = T[:3, 3]
            quat = mat_to_quat(T[None, :3, :3])[0]
        return pos, quat

    def close(self) -> None:
        self.kin.close()


def _msg_stamp(msg, recv_ns: int) -> int:
    header = getattr(msg, "header", None)
    if header is None:
        return recv_ns
    ns = stamp_to_ns(header.stamp)
    return ns if ns != 0 else recv_ns


def _pose_matrix(v: np.ndarray) -> np.ndarray:
    import mujoco

    T = np.eye(4)
    mat = np.zeros(9)
    q = v[3:7] / np.linalg.norm(v[3:7])
    mujoco.mju_quat2Mat(mat, q)
    T[:3, :3] = mat.reshape(3, 3)
    T[:3, 3] = v[:3]
    return T


def decode_image(msg, size=None, topic: str = "") -> np.ndarray:
    """``CompressedImage`` (jpeg/png) or ``Image`` (rgb8/bgr8/rgba8/bgra8/mono8) -> HWC uint8 RGB."""
    import cv2

    data = bytes(msg.data) if not isinstance(msg.data, (bytes, bytearray)) else msg.data
    if hasattr(msg, "encoding"):  # raw Image
        enc = msg.encoding.lower()
        ch = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1}.get(enc)
        if ch is None:
            raise AdapterError(f"{topic}: image encoding {msg.encoding!r} not supported (rgb8, bgr8, rgba8, bgra8, mono8)")
        arr = np.frombuffer(data, np.uint8)
        if arr.size != msg.height * msg.step:
            raise AdapterError(f"{topic}: image data has {arr.size} bytes, expected height*step = {msg.height * msg.step}")
        img = arr.reshape(msg.height, msg.step)[:, : msg.width * ch].reshape(msg.height, msg.width, ch)
        if enc.startswith("bgr"):
            img = img[..., [2, 1, 0]]
        elif enc == "mono8":
            img = np.repeat(img, 3, axis=2)
        img = np.ascontiguousarray(img[..., :3])
    else:
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise AdapterError(f"{topic}: compressed image ({msg.format!r}) could not be decoded")
        img = img[..., ::-1].copy()
    if size is not None and img.shape[:2] != tuple(size):
        img = cv2.resize(img, (size[1], size[0]), interpolation=cv2.INTER_AREA)
    return img
