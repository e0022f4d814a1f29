"""ROS 2 streams -> the exact observation the policy was trained on (GraspCube only).

The parts of the deployment, one module each:

* :mod:`~lerobot_grasp.deploy.config` -- the YAML config (:class:`AdapterConfig`): topics, names, units, frames;
* :mod:`~lerobot_grasp.deploy.sync` -- per-topic buffers, synchronisation on the ``joint_states`` clock, staleness, clock jumps;
* :mod:`~lerobot_grasp.deploy.kinematics` -- the arm's MuJoCo model behind the env's ``PandaController``;
* :mod:`~lerobot_grasp.deploy.images` -- image messages -> RGB arrays;
* this module -- the observation: joints by *name* (``robot.joint_names``, in the order of the
  model's joint1..joint7), finger positions (``robot.finger_joint_names``, from ``joint_states``
  unless ``gripper_states`` names another topic), the cube pose (``geometry_msgs/PoseStamped`` or a
  ``tf2_msgs/TFMessage`` edge ``tf_parent`` -> ``tf_child``, in the robot base frame or a frame of
  ``static_transforms``), units converted to the env's (radians, metres), and the optional cameras.

Fingertip and TCP positions come from the MuJoCo model's kinematics through the same
:class:`~lerobot_grasp.envs.robot.PandaController` the env uses (``agent_pos``, laid out as
:func:`~lerobot_grasp.envs.names.robot_layout`), and ``environment_state`` from the env's
:func:`~lerobot_grasp.envs.tasks.grasp_cube.object_observation` (``GraspCubeTask.env_layout``):
the adapter cannot drift from the simulator's observation.

Deployment is GraspCube-only: the config has one object pose (the cube); a policy of another task
(``export.json`` / ``train_config.json`` ``env_type``) is refused by :meth:`ObservationAdapter.check_policy`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_grasp.deploy.config import AdapterConfig, AdapterError
from lerobot_grasp.deploy.images import decode_image
from lerobot_grasp.deploy.kinematics import RobotKinematics
from lerobot_grasp.deploy.sync import Stamped, TopicSync
from lerobot_grasp.envs.names import robot_layout
from lerobot_grasp.envs.robot import action_dim as mode_dim, mat_to_quat
from lerobot_grasp.envs.scene import FINGER_RANGE, JOINT_LOWER, JOINT_UPPER
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeTask, object_observation

#: The one task deployment builds observations for, and its env type.
TASK, ENV_TYPE = GraspCubeTask, "grasp_cube"


@dataclass
class Observation:
    stamp_ns: int
    state: np.ndarray  # agent_pos
    env_state: np.ndarray | None  # None without an object_pose topic (camera policies)
    q: np.ndarray
    dq: np.ndarray
    fingers: np.ndarray
    images: dict[str, np.ndarray] = field(default_factory=dict)


class ObservationAdapter:
    """Feed decoded messages with :meth:`push`; build observations with :meth:`observation`."""

    def __init__(self, cfg: AdapterConfig, action_mode: str, control_dt: float = 0.04, image_size=None) -> None:
        self.cfg = cfg
        self.action_mode = action_mode
        self.kin = RobotKinematics(action_mode, control_dt)
        self.image_size = image_size
        self.sync = TopicSync(cfg)
        self.topics = self.sync.topics
        self._static = {f: _pose_matrix(np.array(v, dtype=float)) for f, v in cfg.static_transforms.items()}

    # ------------------------------------------------------------------ policy check
    def check_policy(self, input_features: dict[str, tuple], action_dim: int, env_type: str | None = None) -> None:
        """Refuse a policy whose inputs this adapter cannot produce (task, names and shapes)."""
        if env_type is not None and env_type != ENV_TYPE:
            raise AdapterError(
                f"the policy was trained on --env.type={env_type}; deployment builds GraspCube observations only "
                f"(--env.type={ENV_TYPE}: one object pose topic, the cube)"
            )
        want = {OBS_STATE: (robot_layout(self.action_mode).dim,)}
        if self.cfg.object_pose is not None:
            want[OBS_ENV_STATE] = (TASK.env_layout.dim,)
        for name in self.cfg.cameras:
            want[f"observation.images.{name}"] = None
        problems = []
        if OBS_ENV_STATE in input_features and self.cfg.object_pose is None:
            problems.append(f"the policy reads {OBS_ENV_STATE!r} (the cube pose) but the adapter config has "
                            "object_pose: null; give it the pose topic")
            want[OBS_ENV_STATE] = tuple(input_features[OBS_ENV_STATE])
        for key, shape in input_features.items():
            if key not in want:
                problems.append(f"the policy needs {key!r} {tuple(shape)}, which this adapter config does not provide")
            elif want[key] is not None and tuple(shape) != want[key]:
                problems.append(f"{key}: the policy expects shape {tuple(shape)}, the adapter builds {want[key]} (action_mode={self.action_mode})")
        if action_dim != mode_dim(self.action_mode):
            problems.append(f"the policy outputs {action_dim} actions; action_mode {self.action_mode!r} takes {mode_dim(self.action_mode)}")
        if problems:
            raise AdapterError("policy and adapter config do not match:\n  " + "\n  ".join(problems))

    # ------------------------------------------------------------------ input (:class:`TopicSync`)
    def push(self, topic: str, msg: Any, recv_ns: int) -> None:
        """Add one decoded message (any source: rosbags, mcap_ros2, cyclonedds)."""
        self.sync.push(topic, msg, recv_ns)

    def reset(self) -> None:
        self.sync.reset()

    def latest_trigger(self) -> Stamped | None:
        return self.sync.latest_trigger()

    def trigger_at(self, t_ns: int) -> Stamped | None:
        """The freshest joint state stamped at or before ``t_ns``."""
        return self.sync.trigger_at(t_ns)

    def stale_topics(self, now_ns: int | None = None) -> list[str]:
        """Topics with no usable message for the latest joint state (or for ``now_ns``)."""
        return self.sync.stale_topics(now_ns)

    def age_ns(self, stamp_ns: int, now_ns: int) -> int:
        """Age of a robot-stamped message on the receive clock (robot clock offsets cancel; :mod:`sync`)."""
        return self.sync.age_ns(stamp_ns, now_ns)

    # ------------------------------------------------------------------ the observation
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
            m = self.sync.match(part, t)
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
        self.kin.set_state(q, dq, fingers)
        state = self.kin.controller.observe()[0].copy()
        env_state = None
        if "object_pose" in parts:
            pos, quat = self._object_pose(parts["object_pose"].msg)
            env_state = object_observation(pos[None], quat[None], self.kin.controller.tcp_pos())[0]
        images = {}
        if with_images:
            for name in cfg.cameras:
                images[name] = decode_image(parts[f"camera.{name}"].msg, self.image_size, cfg.cameras[name].topic)
        return Observation(t, state, env_state, q, dq, fingers, images)

    def measured_q(self, trigger: Stamped) -> np.ndarray | None:
        """Arm joint positions of ``trigger`` if every non-camera topic is fresh, else None."""
        for part in self.topics:
            if part != "joint_states" and not part.startswith("camera.") and self.sync.match(part, trigger.stamp_ns) is None:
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


def _pose_matrix(v: np.ndarray) -> np.ndarray:
    import mujoco

    T = np.eye(4)
    mat = np.zeros(9)
    q = v[3:7] / np.linalg.norm(v[3:7])
    mujoco.mju_quat2Mat(mat, q)
    T[:3, :3] = mat.reshape(3, 3)
    T[:3, 3] = v[:3]
    return T
