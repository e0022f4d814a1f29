"""The MuJoCo model of the arm behind a :class:`~lerobot_grasp.envs.robot.PandaController`, set from measured joints."""

from __future__ import annotations

import math

import numpy as np

from lerobot_grasp.envs.engine import BatchedSim
from lerobot_grasp.envs.robot import PandaController
from lerobot_grasp.envs.scene import SceneSpec, build_model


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
