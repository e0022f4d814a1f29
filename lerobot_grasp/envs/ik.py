"""Batched inverse kinematics on our MuJoCo Panda model (damped least squares).

Used by the scripted experts and by anything that needs "joint targets that put the TCP there".
Forward kinematics and Jacobians come from MuJoCo itself (``mujoco.batch``), on the very model the
envs simulate, so expert and env agree to machine precision.
"""

from __future__ import annotations

import mujoco
import numpy as np
from mujoco.batch import Batch

from lerobot_grasp.envs.robot import orientation_error
from lerobot_grasp.envs.scene import HOME_QPOS, JOINT_LOWER, JOINT_NAMES, JOINT_UPPER, ObjectSpec, SceneSpec, build_model


class BatchedIK:
    """Joint positions that place the TCP at a pose, for N problems at once."""

    def __init__(self, damping: float = 0.02, iterations: int = 10, posture_gain: float = 0.3) -> None:
        # Kinematics only depend on the robot; objects are irrelevant.
        self.model: mujoco.MjModel = build_model(SceneSpec(objects=[ObjectSpec("cube")]))
        m = self.model
        self.arm_qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in JOINT_NAMES])
        self.arm_dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in JOINT_NAMES])
        self.tcp_site = m.site("tcp").id
        self.hand_body = m.body("hand").id
        self.damping = damping
        self.posture = HOME_QPOS.copy()
        self.posture_gain = posture_gain
        self.iterations = iterations
        self._batch: Batch | None = None

    def _get_batch(self, n: int) -> Batch:
        if self._batch is None or self._batch.nsim != n:
            self._batch = Batch(self.model, nsim=n, nthread=1)
            self._batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
            # Derived fields must be bound before the call that computes them.
            self._batch.bind("site_xpos")
            self._batch.bind("site_xmat")
        return self._batch

    def tcp_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: (N, 7) joint positions -> TCP position (N, 3), rotation (N, 3, 3)."""
        b = self._get_batch(len(q))
        b.bind("qpos")[:, self.arm_qadr] = q
        b.forward(stage=mujoco.mjtStage.mjSTAGE_POS)
        pos = b.bind("site_xpos")[:, self.tcp_site].copy()
        mat = b.bind("site_xmat")[:, self.tcp_site].reshape(-1, 3, 3).copy()
        return pos, mat

    def solve(self, q0: np.ndarray, pos_des: np.ndarray, rot_des: np.ndarray, max_step: float = 0.25) -> np.ndarray:
        """Joint positions near ``q0`` (N, 7) that put the TCP at ``pos_des`` with ``rot_des``."""
        q = np.array(q0, dtype=np.float64)
        b = self._get_batch(len(q))
        body = np.full(len(q), self.hand_body)
        for _ in range(self.iterations):
            pos, mat = self.tcp_pose(q)
            err = np.concatenate([pos_des - pos, orientation_error(mat, rot_des)], axis=1)
            jacp, jacr = b.jac(body, pos)
            jac = np.concatenate([jacp[:, :, self.arm_dadr], jacr[:, :, self.arm_dadr]], axis=1)
            jt = np.swapaxes(jac, 1, 2)
            jjt = jac @ jt + self.damping**2 * np.eye(6)
            pinv = jt @ np.linalg.inv(jjt)  # (N, 7, 6)
            dq = (pinv @ err[..., None])[..., 0]
            # Redundancy: pull towards the home posture inside the Jacobian's null space, so the
            # 7-DoF arm does not drift into awkward configurations over many solves.
            null = np.eye(7) - pinv @ jac
            dq += (null @ (self.posture_gain * (self.posture - q))[..., None])[..., 0]
            q = np.clip(q + np.clip(dq, -max_step, max_step), JOINT_LOWER, JOINT_UPPER)
        return q
