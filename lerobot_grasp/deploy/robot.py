"""A LeRobot ``Robot`` for the ROS 2-connected Panda, so ``lerobot-record`` works on real hardware.

    lerobot-record --robot.type=panda_ros2 --robot.adapter_config=configs/deploy_panda_ros2.yaml \\
        --teleop.type=panda_ros2_leader --teleop.topic=/leader/joint_states \\
        --dataset.repo_id=local/panda_demos --dataset.single_task="Grasp the red cube and lift it." ...

(LeRobot 0.7's ``lerobot-record`` records teleoperation; ``panda_ros2_leader``
(:mod:`lerobot_grasp.deploy.leader`) reads a leader arm's joint positions from ROS 2.)

Observations: the 29 ``agent_pos`` values of the sim (``robot_layout("joint_pos")``: q, dq, gripper
opening, fingertips, previous action; named ``joint1.pos`` ...), then the 10 ``environment_state``
values (``GraspCubeTask.env_layout``: ``cube.x`` ...; deployment is GraspCube-only), built by the
deployment adapter (same code, frames and units as the sim), and the adapter's cameras as
``(H, W, 3)`` images.  LeRobot's recorder stores the floats as one
``observation.state`` vector in this order (its convention); ``lerobot-grasp-convert`` writes
recordings with the sim's split ``observation.state`` / ``observation.environment_state``.

Actions: absolute arm joint targets ``joint1.pos`` .. ``joint7.pos`` [rad] and ``gripper.pos``
(opening per finger, m), passed through the safety layer; ``send_action`` returns what was sent.
"""

from __future__ import annotations

import time

import numpy as np
from lerobot.robots.robot import Robot

from lerobot_grasp.deploy.adapter import TASK, ObservationAdapter
from lerobot_grasp.deploy.config_robot import PandaRos2Config
from lerobot_grasp.envs.names import action_names, robot_layout
from lerobot_grasp.envs.robot import gripper_to_action, normalize_joint_pos

#: The sim's names (joint_pos layout; ``state_layout=joined``, as ``--robot.type=sim`` records).
ACTION_NAMES = action_names("joint_pos")
ARM_ACTIONS, GRIPPER_ACTION = ACTION_NAMES[:-1], ACTION_NAMES[-1]
OBS_NAMES = robot_layout("joint_pos").names + TASK.env_layout.names


class PandaRos2(Robot):
    config_class = PandaRos2Config
    name = "panda_ros2"
    #: lerobot-record stores what send_action returns: the commands after the safety layer, in the
    #: action names and units (absolute joint targets), not the teleoperator's raw targets.
    record_sent_action = True

    def __init__(self, config: PandaRos2Config) -> None:
        super().__init__(config)
        from lerobot_grasp.deploy.config import AdapterConfig

        self.config = config
        self.adapter_cfg = AdapterConfig.from_yaml(config.adapter_config)
        if self.adapter_cfg.object_pose is None:
            from lerobot_grasp.deploy.config import AdapterError

            raise AdapterError(f"{config.adapter_config}: object_pose is null, but the panda_ros2 robot records the "
                               "sim robot's layout, which includes the cube pose; give it the pose topic")
        self.cameras = {}  # images come from ROS topics, not LeRobot camera drivers
        self._source = self._sink = self._adapter = self._safety = None
        self._last_obs = None

    @property
    def observation_features(self) -> dict:
        h, w = self.config.image_size
        return {**{n: float for n in OBS_NAMES}, **{cam: (h, w, 3) for cam in self.adapter_cfg.cameras}}

    @property
    def action_features(self) -> dict:
        return {n: float for n in ACTION_NAMES}

    @property
    def is_connected(self) -> bool:
        return self._source is not None

    @property
    def is_calibrated(self) -> bool:
        return True  # the arm's own controller is calibrated; nothing to do here

    def calibrate(self) -> None:
        pass

    def configure(self) -> None:
        pass

    def connect(self, calibrate: bool = True) -> None:
        from lerobot_grasp.deploy.commands import DdsSink, RclpySink
        from lerobot_grasp.deploy.safety import SafetyFilter
        from lerobot_grasp.deploy.sources import DdsSource, RclpySource, wait_for_topics

        if self.is_connected:
            raise RuntimeError(f"{self} is already connected")
        cfg = self.adapter_cfg
        if self.config.source == "dds":
            self._source = DdsSource(cfg, loopback=self.config.loopback, interface=self.config.dds_interface)
            wait_for_topics(self._source, self.config.connect_timeout_s)
            self._sink = DdsSink(cfg, self._source.dp)
        elif self.config.source == "rclpy":
            self._source = RclpySource(cfg)
            self._sink = RclpySink(cfg, self._source.node)
        else:
            raise ValueError(f"robot.source must be 'dds' or 'rclpy', got {self.config.source!r}")
        self._adapter = ObservationAdapter(cfg, "joint_pos", control_dt=1.0 / self.config.fps, image_size=self.config.image_size)
        self._safety = SafetyFilter(cfg.safety, 1.0 / self.config.fps)
        # The first observation may take as long as the topics (a driver still starting up).
        obs = self._wait_observation(max(self.config.connect_timeout_s, self.config.observation_timeout_s))
        self._adapter.kin.reset_controller(obs.q, obs.fingers)
        self._safety.start(obs.q, float(np.mean(obs.fingers)))

    def _wait_observation(self, timeout_s: float | None = None):
        timeout_s = self.config.observation_timeout_s if timeout_s is None else timeout_s
        deadline = time.monotonic() + timeout_s
        while True:
            for topic, msg, recv in self._source.poll(0.01):
                self._adapter.push(topic, msg, recv)
            obs = self._adapter.observation()
            if obs is not None and self._adapter.age_ns(obs.stamp_ns, time.time_ns()) <= self.adapter_cfg.safety.watchdog_s * 1e9 * 10:
                return obs
            if time.monotonic() > deadline:
                raise TimeoutError(
                    f"{self}: no synchronised observation within {timeout_s} s; stale topics: "
                    f"{self._adapter.stale_topics(time.time_ns())}"
                )

    def get_observation(self) -> dict:
        if not self.is_connected:
            raise ConnectionError(f"{self} is not connected")
        obs = self._wait_observation()
        self._last_obs = obs
        values = np.concatenate([obs.state, obs.env_state])
        out = {n: float(v) for n, v in zip(OBS_NAMES, values)}
        out.update(obs.images)
        return out

    def send_action(self, action: dict) -> dict:
        if not self.is_connected:
            raise ConnectionError(f"{self} is not connected")
        from lerobot_grasp.deploy.commands import command_messages

        missing = [n for n in ACTION_NAMES if n not in action]
        if missing:
            raise KeyError(f"{self}: action lacks {missing}; expected {ACTION_NAMES}")
        arm = np.array([float(action[n]) for n in ARM_ACTIONS])
        fresh = (self._last_obs is not None
                 and self._adapter.age_ns(self._last_obs.stamp_ns, time.time_ns()) <= self.adapter_cfg.safety.watchdog_s * 1e9)
        q = None if self._last_obs is None else self._last_obs.q
        arm_cmd, grip_cmd, _held = self._safety(arm, float(action[GRIPPER_ACTION]), fresh, q)
        now = time.time_ns()
        self._sink.send(command_messages(self.adapter_cfg, arm_cmd, grip_cmd, 1.0 / self.config.fps), now)
        # The previous action of the next observation, in the env's joint_pos normalisation.
        self._adapter.kin.controller.last_action[0] = np.concatenate([normalize_joint_pos(arm_cmd), [gripper_to_action(grip_cmd)]])
        return {**{n: float(v) for n, v in zip(ARM_ACTIONS, arm_cmd)}, GRIPPER_ACTION: float(grip_cmd)}

    def hold(self) -> None:
        """Command the arm to stay where it is measured (lerobot-rollout's pauses and resets)."""
        if not self.is_connected:
            raise ConnectionError(f"{self} is not connected")
        obs = self._last_obs if self._last_obs is not None else self._wait_observation()
        self.send_action({**{n: float(v) for n, v in zip(ARM_ACTIONS, obs.q)}, GRIPPER_ACTION: float(self._safety.last_gripper)})

    def disconnect(self) -> None:
        if not self.is_connected:
            return
        self._sink.close()
        self._source.close()
        self._adapter.close()
        self._source = self._sink = self._adapter = None
