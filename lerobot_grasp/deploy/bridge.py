"""Sim-as-robot: GraspCube in MuJoCo speaking ROS 2 over DDS, for closed-loop rehearsals.

The bridge is the robot: in real time at ``rate_hz`` (default 50 Hz; above 100 Hz, the training
physics step of 10 ms, it simulates at ``1 / rate_hz`` instead, e.g. 1 ms at 1 kHz) it publishes
``sensor_msgs/JointState`` (arm + fingers, by name) and the cube's ``geometry_msgs/PoseStamped``
in the base frame, stamped with the wall clock; waits up to ``command_wait`` of a period for the
runner's ``JointTrajectory`` commands, writes them into the position servos' targets (as a
ros2_control position interface would) and steps the physics for one period.  The env's own
task code scores every 25 Hz control step (success, grasp...), so success here means exactly
what it means in ``lerobot-eval``.

Episodes: ``/lerobot_grasp/episode`` (``std_msgs/String``, JSON ``{"event": "start"|"end", ...}``)
announces each reset, so a runner can start its controller state fresh (a real robot simply
starts where it stands).
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field

import numpy as np

from lerobot_grasp.deploy.config import AdapterConfig, TopicConfig
from lerobot_grasp.deploy.commands import parse_positions
from lerobot_grasp.deploy.ros2_types import (CompressedImage, Header, Image, JointState, Point, Pose, PoseStamped, Quaternion,
                                            String, ns_to_stamp)
from lerobot_grasp.deploy.sources import is_valid_sample
from lerobot_grasp.envs.scene import PHYSICS_DT
from lerobot_grasp.envs.vector_env import ManipulationVectorEnv

EPISODE_TOPIC = "/lerobot_grasp/episode"
log = logging.getLogger(__name__)


def camera_messages(env: ManipulationVectorEnv, cfg: AdapterConfig, stamp_ns: int, size: tuple[int, int], i: int = 0):
    """The adapter config's cameras of env ``i`` as ``sensor_msgs/Image`` (rgb8) or ``CompressedImage``
    (jpeg) messages: ``[(topic, type, msg)]``, rendered as the env renders its camera observations."""
    if not cfg.cameras:
        return []
    frames = env.render_cameras(env_ids=[i], cameras=tuple(cfg.cameras), size=size)
    out = []
    for name, tc in cfg.cameras.items():
        img = frames[name][0]
        header = Header(stamp=ns_to_stamp(stamp_ns), frame_id=f"{name}_camera")
        if tc.type == "sensor_msgs/msg/Image":
            h, w = img.shape[:2]
            msg = Image(header=header, height=h, width=w, encoding="rgb8", is_bigendian=0, step=3 * w,
                        data=img.tobytes())
        else:
            import cv2

            ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 95])
            msg = CompressedImage(header=header, format="jpeg", data=buf.tobytes())
        out.append((tc.topic, tc.type, msg))
    return out


def sim_state_messages(env: ManipulationVectorEnv, cfg: AdapterConfig, stamp_ns: int, i: int = 0):
    """The ROS 2 messages a robot in env ``i``'s state would publish: ``[(topic, type, msg)]``."""
    ctl, sim, task = env.controller, env.sim, env._task
    q = sim.qpos[i, ctl.arm_qadr]
    dq = sim.qvel[i, ctl.arm_dadr]
    fq = sim.qpos[i, ctl.finger_qadr]
    fdq = sim.qvel[i, ctl.finger_dadr]
    a, lng = cfg.angle_scale, cfg.length_scale
    header = Header(stamp=ns_to_stamp(stamp_ns), frame_id="")
    js = JointState(
        header=header,
        name=list(cfg.robot.joint_names) + list(cfg.robot.finger_joint_names),
        position=(q / a).tolist() + (fq / lng).tolist(),
        velocity=(dq / a).tolist() + (fdq / lng).tolist(),
        effort=[],
    )
    cp = task.cube_pos()[i] / lng
    cq = sim.qpos[i, task.cube_qadr + 3 : task.cube_qadr + 7]
    pose = PoseStamped(
        header=Header(stamp=ns_to_stamp(stamp_ns), frame_id=cfg.robot.base_frame),
        pose=Pose(Point(*map(float, cp)), Quaternion(x=float(cq[1]), y=float(cq[2]), z=float(cq[3]), w=float(cq[0]))),
    )
    # The joint state (the runner's tick trigger) goes last, so the pose of the same instant is
    # already there when it triggers.
    out = [(cfg.object_pose.topic, cfg.object_pose.type, pose)] if cfg.object_pose is not None else []
    return out + [(cfg.joint_states.topic, cfg.joint_states.type, js)]


@dataclass
class EpisodeResult:
    seed: int
    success: bool
    steps: int
    commands: int
    missed_ticks: int
    round_trip_ms: list[float] = field(default_factory=list)


class SimBridge:
    def __init__(self, cfg: AdapterConfig, action_mode: str = "ee_delta_pos_yaw", curriculum_level: int = 3,
                 rate_hz: float = 50.0, command_wait: float = 0.5, loopback: bool = True, dp=None,
                 interface: str | None = None, episode_length_s: float | None = None,
                 camera_size: tuple[int, int] = (64, 64)) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader

        from lerobot_grasp.deploy.sources import dds_topic, describe_dds, participant, ros_qos

        from lerobot_grasp.envs.configs import GraspCubeEnv

        self.cfg = cfg
        # A robot that publishes faster than the training physics step (a 1 kHz driver): the
        # bridge simulates at its own period instead (finer, the same contacts; docs/DEPLOY.md).
        fine = {"physics_dt": 1.0 / rate_hz} if rate_hz * PHYSICS_DT > 1.0 + 1e-9 else {}
        if episode_length_s is not None:  # longer episodes for a human teleoperating the sim arm
            fine["episode_length_s"] = float(episode_length_s)
        env_cfg = GraspCubeEnv(action_mode=action_mode, curriculum_level=curriculum_level, obs_type="state")
        self.env = env_cfg.make_batched(1, num_threads=1, **fine)
        task_cfg = self.env.cfg
        physics_dt = task_cfg.physics_dt
        sub = 1.0 / (rate_hz * physics_dt)
        per_step = task_cfg.frame_skip / sub
        if abs(sub - round(sub)) > 1e-6 or abs(per_step - round(per_step)) > 1e-6:
            raise ValueError(f"rate_hz={rate_hz}: the period must be a whole number of physics steps dividing the 25 Hz control step")
        self.env.sim.frame_skip = int(round(sub))
        self.ticks_per_step = int(round(per_step))
        self.period = 1.0 / rate_hz
        self.command_wait = command_wait * self.period
        self.max_steps = task_cfg.max_episode_steps
        self.dp = dp or participant(cfg.domain_id, loopback, interface)
        log.info("bridge: %s", describe_dds(self.dp, loopback, interface))
        self.writers = {}
        #: Cameras (the adapter config's) publish once per 25 Hz control step, at this size.
        self.camera_size = tuple(camera_size)
        topics = [cfg.joint_states, cfg.object_pose, *cfg.cameras.values(), TopicConfig(EPISODE_TOPIC, "std_msgs/msg/String")]
        for tc in (t for t in topics if t is not None):
            self.writers[tc.topic] = DataWriter(self.dp, dds_topic(self.dp, tc.topic, tc.type), qos=ros_qos(tc.qos, tc.type))
        c = cfg.commands
        self.arm_reader = DataReader(self.dp, dds_topic(self.dp, c.arm.topic, c.arm.type), qos=ros_qos(c.arm.qos, c.arm.type))
        self.grip_reader = DataReader(self.dp, dds_topic(self.dp, c.gripper.topic, c.gripper.type), qos=ros_qos(c.gripper.qos, c.gripper.type))
        self.waitset = WaitSet(self.dp)
        self.waitset.attach(ReadCondition(self.arm_reader, SampleState.Any | ViewState.Any | InstanceState.Any))
        self.bad_commands = 0
        self._arm_cmd: np.ndarray | None = None  # newest commands of this episode (joint targets, finger opening)
        self._grip_cmd: float | None = None

    def wait_for_runner(self, timeout_s: float = 30.0, episode_grace_s: float = 2.0) -> bool:
        """Wait for a runner: a command publisher and subscribers of the state topics.

        A listener of the episode topic (``lerobot-grasp-deploy --episode_topic``) is waited for
        ``episode_grace_s`` more (discovery of one participant's readers is not simultaneous); a
        client without one (the ``panda_ros2`` LeRobot robot) is served after that grace."""
        deadline = time.monotonic() + timeout_s
        states = [w for t, w in self.writers.items() if t != EPISODE_TOPIC]
        while time.monotonic() < deadline:
            if self.arm_reader.get_subscription_matched_status().current_count > 0 and all(w.get_matched_subscriptions() for w in states):
                grace = time.monotonic() + episode_grace_s
                while time.monotonic() < grace and not self.writers[EPISODE_TOPIC].get_matched_subscriptions():
                    time.sleep(0.05)
                if not self.writers[EPISODE_TOPIC].get_matched_subscriptions():
                    log.info("bridge: nobody listens to %s: episodes start unannounced", EPISODE_TOPIC)
                return True
            time.sleep(0.05)
        return False

    def _publish_state(self, stamp_ns: int, cameras: bool = False) -> None:
        msgs = sim_state_messages(self.env, self.cfg, stamp_ns)
        if cameras:  # before the joint state (the trigger): the frames of this instant are there when it fires
            msgs = camera_messages(self.env, self.cfg, stamp_ns, self.camera_size) + msgs
        for topic, _t, msg in msgs:
            self.writers[topic].write(msg)

    def _announce(self, **payload) -> None:
        self.writers[EPISODE_TOPIC].write(String(data=json.dumps(payload)))

    def _apply_commands(self) -> int:
        """Take the commands that arrived; the newest arm and gripper ones are what :meth:`_follow` tracks."""
        n, arm, grip = 0, None, None
        for msg in self.arm_reader.take(N=64):
            if not is_valid_sample(msg):  # the runner left: a state change, not a command
                continue
            try:
                q = parse_positions(msg, self.cfg.robot.joint_names) * self.cfg.angle_scale
            except ValueError as exc:
                self.bad_commands += 1
                log.warning("bridge: ignoring arm command: %s", exc)
                continue
            if np.all(np.isfinite(q)):
                arm = q
                n += 1
        for msg in self.grip_reader.take(N=64):
            if not is_valid_sample(msg):
                continue
            try:
                f = parse_positions(msg, self.cfg.robot.finger_joint_names) * self.cfg.length_scale
            except ValueError:
                self.bad_commands += 1
                continue
            if np.all(np.isfinite(f)):
                grip = float(np.mean(f))
        if arm is not None:
            self._arm_cmd = arm
        if grip is not None:
            self._grip_cmd = grip
        return n

    def _follow(self) -> None:
        """One tick of the simulated arm's joint position interface: the setpoint moves towards the
        newest command under the Panda's velocity/acceleration limits (as the real arm's would, or
        abort), on every tick -- a robot faster than its command stream keeps moving between commands."""
        if self._arm_cmd is None and self._grip_cmd is None:
            return  # no command yet this episode: hold the reset pose
        ctl = self.env.controller
        ctl.track(ctl.arm_target[:1] if self._arm_cmd is None else self._arm_cmd[None],
                  ctl.gripper_command[:1] if self._grip_cmd is None else np.array([self._grip_cmd]), self.period)

    def run_episode(self, seed: int, settle_s: float = 0.3) -> EpisodeResult:
        env = self.env
        env.reset(seed=[int(seed)])
        self._arm_cmd, self._grip_cmd = None, None
        self._announce(event="start", seed=int(seed))
        time.sleep(settle_s)
        for r in (self.arm_reader, self.grip_reader):  # drop commands of the previous episode
            r.take(N=256)
        success, commands, missed, rtt = False, 0, 0, []
        t_next = time.perf_counter()
        ticks = self.max_steps * self.ticks_per_step
        for k in range(ticks):
            t_pub = time.perf_counter()
            self._publish_state(time.time_ns(), cameras=k % self.ticks_per_step == 0)
            got = 0
            deadline = t_pub + self.command_wait
            while got == 0:
                remaining = deadline - time.perf_counter()
                if remaining <= 0:
                    break
                self.waitset.wait(int(remaining * 1e9))
                got = self._apply_commands()
            if got:
                rtt.append((time.perf_counter() - t_pub) * 1e3)
                commands += 1
            else:
                missed += 1
            self._follow()
            env.sim.step()
            if (k + 1) % self.ticks_per_step == 0:
                _r, info = env._task.evaluate()
                success = bool(info["is_success"][0])
                if env._task.terminated()[0]:
                    break
            t_next += self.period
            delay = t_next - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            else:
                t_next = time.perf_counter()
        self._announce(event="end", seed=int(seed), success=success)
        return EpisodeResult(int(seed), success, (k + 1) // self.ticks_per_step, commands, missed, rtt)

    def close(self) -> None:
        self.env.close()
