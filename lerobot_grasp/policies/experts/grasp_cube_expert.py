"""Scripted GraspCube expert: approach, descend, close, lift, hold -- batch-first.

It reads only what the policy sees (``observation.state`` and ``observation.environment_state``)
and emits ``joint_pos`` actions, so it runs unchanged inside ``lerobot-eval`` and the recorder.
Each env follows a small phase machine; the phase advances on measured conditions (TCP reached
its waypoint, fingers closed, cube height), and falls back to approaching again if the cube
slipped out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_grasp.envs.ik import BatchedIK
from lerobot_grasp.envs.names import PROPRIO_LAYOUT
from lerobot_grasp.envs.robot import normalize_joint_pos, orientation_error, rot_z
from lerobot_grasp.envs.scene import HOME_QPOS
from lerobot_grasp.envs.tasks.grasp_cube import ENV_LAYOUT

APPROACH, DESCEND, CLOSE, LIFT = 0, 1, 2, 3

# Where it reads agent_pos (the measured part, the same in every action mode) and environment_state.
Q, GRIP = PROPRIO_LAYOUT.slice("joint.pos"), PROPRIO_LAYOUT.index("gripper.opening")
CUBE_POS, CUBE_QUAT = ENV_LAYOUT.slice("cube.pos"), ENV_LAYOUT.slice("cube.quat")


@dataclass
class GraspExpertParams:
    pregrasp_height: float = 0.10  # m above the cube centre
    grasp_depth: float = 0.0  # TCP this far below the cube centre when closing [m]
    lift_height: float = 0.30  # target height of the TCP while holding [m]
    max_tcp_step: float = 0.05  # m per control step of the TCP waypoint (1.25 m/s at 25 Hz)
    reach_tol: float = 0.012  # m
    yaw_tol: float = 0.08  # rad
    close_steps: int = 8  # control steps spent closing before lifting
    settle_steps: int = 10  # control steps of descent after which 2 x reach_tol is close enough
    regrasp_height: float = 0.035  # cube below this while "lifting" with closed fingers -> retry


def cube_yaw(quat: np.ndarray) -> np.ndarray:
    """Yaw of the cube about world z (its tilt is ignored: it rests on a face)."""
    w, x, y, z = quat.T
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def grasp_yaw(yaw: np.ndarray) -> np.ndarray:
    """A cube is 90-degree symmetric: the equivalent yaw in [-pi/4, pi/4)."""
    return (yaw + np.pi / 4) % (np.pi / 2) - np.pi / 4


class GraspCubeExpert:
    """Batched scripted controller; ``act(agent_pos, env_state) -> (N, 8) joint_pos actions``."""

    def __init__(self, params: GraspExpertParams | None = None) -> None:
        self.p = params or GraspExpertParams()
        self.ik = BatchedIK()
        _, self.home_rot = self.ik.tcp_pose(HOME_QPOS[None])
        self.phase = np.zeros(0, dtype=np.int64)
        self.timer = np.zeros(0, dtype=np.int64)
        self.waypoint = np.zeros((0, 3))

    def reset(self, env_ids=None) -> None:
        """Start new episodes for all envs (or ``env_ids``)."""
        if env_ids is None:
            self.phase = np.zeros(0, dtype=np.int64)
            return
        self.phase[env_ids] = APPROACH
        self.timer[env_ids] = 0
        self.waypoint[env_ids] = np.nan

    def _ensure(self, n: int) -> None:
        if len(self.phase) != n:
            self.phase = np.full(n, APPROACH, dtype=np.int64)
            self.timer = np.zeros(n, dtype=np.int64)
            self.waypoint = np.full((n, 3), np.nan)

    def act(self, agent_pos: np.ndarray, env_state: np.ndarray) -> np.ndarray:
        p = self.p
        n = len(agent_pos)
        self._ensure(n)
        q = agent_pos[:, Q]
        cube = env_state[:, CUBE_POS]
        tcp, tcp_rot = self.ik.tcp_pose(q)
        # Of the cube's four equivalent yaws, the one nearest the hand's (not a fixed [-pi/4, pi/4)
        # window): a cube turned near 45 degrees must not flip the wrist by 90 degrees from one step
        # to the next (one-frame joint-7 spikes in the demos).  Never more than 90 degrees from home.
        rel = tcp_rot @ np.swapaxes(self.home_rot, -1, -2)
        hand_yaw = np.arctan2(rel[:, 1, 0], rel[:, 0, 0])
        c_yaw = cube_yaw(env_state[:, CUBE_QUAT])
        yaw_des = hand_yaw + grasp_yaw(c_yaw - hand_yaw)
        yaw_des = np.where(np.abs(yaw_des) > np.pi / 2, grasp_yaw(c_yaw), yaw_des)
        rot_des = rot_z(yaw_des) @ self.home_rot
        yaw_err = np.linalg.norm(orientation_error(tcp_rot, rot_des), axis=1)

        above = cube + np.array([0.0, 0.0, p.pregrasp_height])
        at_grasp = cube - np.array([0.0, 0.0, p.grasp_depth])
        # Phase transitions, on measured conditions.
        ph = self.phase
        reached_above = (np.linalg.norm(tcp - above, axis=1) < p.reach_tol) & (yaw_err < p.yaw_tol)
        grasp_err = np.linalg.norm(tcp - at_grasp, axis=1)
        # Close when at the grasp pose, or when the descent has settled close enough (near the
        # base the arm cannot always servo to millimetres; the open fingers tolerate 1.5 cm).
        reached_grasp = (grasp_err < p.reach_tol * 0.7) | ((grasp_err < 2 * p.reach_tol) & (self.timer >= p.settle_steps))
        self.timer += 1
        ph = np.where((ph == APPROACH) & reached_above, DESCEND, ph)
        ph = np.where((ph == DESCEND) & (self.phase == DESCEND) & reached_grasp, CLOSE, ph)
        ph = np.where((ph == CLOSE) & (self.phase == CLOSE) & (self.timer >= p.close_steps), LIFT, ph)
        # Missed or dropped: fingers (nearly) fully closed with the cube still on the table.
        missed = (ph == LIFT) & (agent_pos[:, GRIP] < 0.01) & (cube[:, 2] < p.regrasp_height)
        ph = np.where(missed, APPROACH, ph)
        new_lift = (ph == LIFT) & (self.phase != LIFT)
        self.timer = np.where(ph != self.phase, 0, self.timer)
        self.phase = ph

        goal = np.where((ph == APPROACH)[:, None], above, at_grasp)
        lift_goal = np.column_stack([tcp[:, 0], tcp[:, 1], np.full(n, p.lift_height)])
        self.waypoint = np.where(new_lift[:, None], lift_goal, self.waypoint)
        goal = np.where((ph == LIFT)[:, None], self.waypoint, goal)
        goal = np.where((ph == CLOSE)[:, None], at_grasp, goal)
        # Approach high first: never sweep through the clutter at table height.
        low = (ph == APPROACH) & (np.linalg.norm(tcp[:, :2] - cube[:, :2], axis=1) > 0.03)
        goal[:, 2] = np.where(low, np.maximum(goal[:, 2], cube[:, 2] + p.pregrasp_height), goal[:, 2])

        delta = goal - tcp
        dist = np.linalg.norm(delta, axis=1, keepdims=True)
        step_target = tcp + delta * np.minimum(1.0, p.max_tcp_step / np.maximum(dist, 1e-9))
        q_des = self.ik.solve(q, step_target, rot_des)
        grip = np.where(ph >= CLOSE, -1.0, 1.0)
        return np.concatenate([normalize_joint_pos(q_des), grip[:, None]], axis=1).astype(np.float32)

