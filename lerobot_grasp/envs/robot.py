"""The Franka Panda as the tasks see it: action modes, joint targets, robot observation.

Batch-first: every method works on ``(N, ...)`` arrays, whether N is 1 or 4096.  Shared by every
task; a task only adds its objects, reset distribution, object observation and reward.

Action modes (``action_mode``), all normalised to [-1, 1] with the gripper last:

* ``joint_pos`` (default, 8-D): absolute joint position targets, ``-1..1`` mapped linearly onto
  each joint's limits; gripper ``-1`` closed .. ``+1`` open (0..0.04 m per finger).
* ``joint_vel`` (8-D): joint velocity commands as a fraction of the velocity limits, integrated
  into the position target each control step.
* ``ee_delta`` (7-D): Cartesian TCP displacement (``max_ee_step`` metres per step per axis) and
  rotation (``max_ee_rot_step`` radians per step, world-frame axis-angle), solved by damped
  least-squares differential IK on the MuJoCo model.
* ``ee_delta_pos`` (4-D): TCP displacement only; the hand keeps pointing down at its home yaw
  (ManiSkill's ``pd_ee_delta_pos``).
* ``ee_delta_pos_yaw`` (5-D): TCP displacement plus a yaw rate (``max_ee_rot_step`` rad per
  step, hand yaw within +-``MAX_YAW`` of home), the hand pointing down: top-down grasping with
  the fewest dimensions (what the PPO preset uses).

In every mode the commanded joint targets move at most ``joint_speed_scale`` x the published
joint velocity limits per second, so a jumpy policy cannot make the servo exceed them (and what
runs on the real arm is smooth).
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_grasp.envs.engine import BatchedSim
from lerobot_grasp.envs.scene import (
    FINGER_JOINT_NAMES,
    FINGER_RANGE,
    HOME_QPOS,
    JOINT_LOWER,
    JOINT_NAMES,
    JOINT_UPPER,
    JOINT_VEL_LIMIT,
)

ACTION_MODES = ("joint_pos", "joint_vel", "ee_delta", "ee_delta_pos", "ee_delta_pos_yaw")
NUM_ARM_JOINTS = 7
#: Incremental modes keep the joint target within this distance of the measured joints [rad]:
#: enough to cover the servo's tracking lag, small enough that a blocked arm (pushing into the
#: table) does not wind up a target that later commands must first unwind.
MAX_TARGET_LEAD = {"joint_vel": 0.3, "ee_delta": 0.1, "ee_delta_pos": 0.1, "ee_delta_pos_yaw": 0.1}
#: Box the Cartesian modes keep the commanded TCP in (robot base frame, metres); its floor
#: keeps the fingertips 1 mm above the table.
TCP_WORKSPACE = (np.array([0.15, -0.45, 0.013]), np.array([0.85, 0.45, 0.6]))
#: Hand yaw range of ``ee_delta_pos_yaw`` around the home yaw [rad] (a cube is 90-degree symmetric).
MAX_YAW = 1.6


def action_dim(action_mode: str) -> int:
    if action_mode not in ACTION_MODES:
        raise ValueError(f"unknown action_mode {action_mode!r}; choose one of {ACTION_MODES}")
    return {"ee_delta": 7, "ee_delta_pos": 4, "ee_delta_pos_yaw": 5}.get(action_mode, 8)


def robot_state_dim(action_mode: str) -> int:
    """Length of ``agent_pos``: q (7), dq (7), gripper opening (1), fingertips (6), last action."""
    return 7 + 7 + 1 + 6 + action_dim(action_mode)


def normalize_joint_pos(q: np.ndarray) -> np.ndarray:
    """Joint positions -> [-1, 1] over the joint limits (inverse of the ``joint_pos`` action)."""
    return 2.0 * (q - JOINT_LOWER) / (JOINT_UPPER - JOINT_LOWER) - 1.0


def unnormalize_joint_pos(a: np.ndarray) -> np.ndarray:
    return JOINT_LOWER + (np.asarray(a) + 1.0) * 0.5 * (JOINT_UPPER - JOINT_LOWER)


def gripper_to_action(finger_opening: np.ndarray) -> np.ndarray:
    """Per-finger opening [m] -> gripper action in [-1, 1]."""
    lo, hi = FINGER_RANGE
    return 2.0 * (np.asarray(finger_opening) - lo) / (hi - lo) - 1.0


class PandaController:
    """Turns normalised actions into actuator targets, vectorised over envs."""

    def __init__(
        self,
        sim: BatchedSim,
        action_mode: str = "joint_pos",
        control_dt: float = 0.04,
        joint_speed_scale: float = 1.0,
        max_ee_step: float = 0.02,
        max_ee_rot_step: float = 0.1,
        ik_damping: float = 0.05,
    ) -> None:
        self.sim = sim
        self.action_mode = action_mode
        self.action_dim = action_dim(action_mode)
        self.control_dt = control_dt
        self.max_joint_step = JOINT_VEL_LIMIT * joint_speed_scale * control_dt
        self.max_ee_step = max_ee_step
        self.max_ee_rot_step = max_ee_rot_step
        self.ik_damping = ik_damping
        m = sim.model
        self.arm_qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in JOINT_NAMES])
        self.arm_dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in JOINT_NAMES])
        self.finger_qadr = np.array([m.jnt_qposadr[m.joint(n).id] for n in FINGER_JOINT_NAMES])
        self.finger_dadr = np.array([m.jnt_dofadr[m.joint(n).id] for n in FINGER_JOINT_NAMES])
        self.tcp_site = m.site("tcp").id
        self.hand_body = m.body("hand").id
        self.fingertip_sites = np.array([m.site("left_fingertip").id, m.site("right_fingertip").id])
        n = sim.num_envs
        #: Current arm joint targets (N, 7) and gripper target per finger (N,).
        self.arm_target = np.tile(HOME_QPOS, (n, 1))
        self.gripper_target = np.full(n, FINGER_RANGE[1])
        #: TCP orientation at the home pose (held by ``ee_delta_pos``).
        self.home_rot = _home_tcp_rot(sim.model)
        #: Commanded hand yaw of ``ee_delta_pos_yaw`` (relative to home).
        self.yaw_target = np.zeros(n)
        #: Last (clipped) action, part of the observation.
        self.last_action = np.zeros((n, self.action_dim))

    # ------------------------------------------------------------------ reset
    def reset(self, ids: np.ndarray, arm_qpos: np.ndarray, finger_opening: np.ndarray) -> None:
        """Place the robot of envs ``ids`` at rest at ``arm_qpos`` with the given finger opening."""
        sim = self.sim
        sim.qpos[np.ix_(ids, self.arm_qadr)] = arm_qpos
        sim.qpos[np.ix_(ids, self.finger_qadr)] = finger_opening[:, None]
        sim.qvel[np.ix_(ids, self.arm_dadr)] = 0.0
        sim.qvel[np.ix_(ids, self.finger_dadr)] = 0.0
        self.arm_target[ids] = arm_qpos
        self.gripper_target[ids] = finger_opening
        self.yaw_target[ids] = 0.0
        self.last_action[ids] = self._rest_action(arm_qpos, finger_opening)
        self._write_ctrl(ids)

    def _rest_action(self, arm_qpos: np.ndarray, finger_opening: np.ndarray) -> np.ndarray:
        """The action that holds the robot where it is (what ``last_action`` starts as)."""
        grip = gripper_to_action(finger_opening)[:, None]
        if self.action_mode == "joint_pos":
            return np.concatenate([normalize_joint_pos(arm_qpos), grip], axis=1)
        return np.concatenate([np.zeros((len(arm_qpos), self.action_dim - 1)), grip], axis=1)

    # ------------------------------------------------------------------ actions
    def apply(self, action: np.ndarray) -> None:
        """Write actuator targets for a validated, clipped ``(N, action_dim)`` action."""
        sim = self.sim
        q = sim.qpos[:, self.arm_qadr]
        if self.action_mode == "joint_pos":
            desired = unnormalize_joint_pos(action[:, :7])
        elif self.action_mode == "joint_vel":
            desired = self.arm_target + action[:, :7] * JOINT_VEL_LIMIT * self.control_dt
        elif self.action_mode == "ee_delta_pos":
            desired = self.arm_target + self._diff_ik_pos(action[:, :3])
        elif self.action_mode == "ee_delta_pos_yaw":
            self.yaw_target = np.clip(self.yaw_target + action[:, 3] * self.max_ee_rot_step, -MAX_YAW, MAX_YAW)
            desired = self.arm_target + self._diff_ik_pos(action[:, :3], self.yaw_target)
        else:
            # Integrate the Cartesian command on the commanded configuration (the servo lags the
            # target), with the Jacobian at the measured one; bounded wind-up below.
            desired = self.arm_target + self._diff_ik(action[:, :6])
        step = np.clip(desired - self.arm_target, -self.max_joint_step, self.max_joint_step)
        target = self.arm_target + step
        if self.action_mode != "joint_pos":  # no wind-up when the arm is blocked
            # Shrink the lead as a whole (not per joint), so the commanded direction is kept.
            lead = target - q
            worst = np.abs(lead).max(axis=1, keepdims=True)
            target = q + lead * np.minimum(1.0, MAX_TARGET_LEAD[self.action_mode] / np.maximum(worst, 1e-12))
        self.arm_target = np.clip(target, JOINT_LOWER, JOINT_UPPER)
        lo, hi = FINGER_RANGE
        self.gripper_target = lo + (action[:, -1] + 1.0) * 0.5 * (hi - lo)
        self.last_action[:] = action
        self._write_ctrl(None)

    def _write_ctrl(self, ids: np.ndarray | None) -> None:
        sel = slice(None) if ids is None else ids
        self.sim.ctrl[sel, :7] = self.arm_target[sel]
        self.sim.ctrl[sel, 7] = self.gripper_target[sel]

    def _diff_ik(self, delta: np.ndarray) -> np.ndarray:
        """Damped least-squares joint step for a TCP twist ``delta`` (N, 6) in [-1, 1]."""
        sim = self.sim
        tcp = sim.site_xpos[:, self.tcp_site]
        jacp, jacr = sim.batch.jac(np.full(sim.num_envs, self.hand_body), tcp)
        jac = np.concatenate([jacp[:, :, self.arm_dadr], jacr[:, :, self.arm_dadr]], axis=1)
        err = np.concatenate(
            [delta[:, :3] * self.max_ee_step, delta[:, 3:6] * self.max_ee_rot_step], axis=1
        )
        return dls_step(jac, err, self.ik_damping)

    def _diff_ik_pos(self, delta: np.ndarray, yaw: np.ndarray | None = None) -> np.ndarray:
        """Joint step for a TCP displacement, holding the home orientation (turned by ``yaw``)."""
        sim = self.sim
        tcp = sim.site_xpos[:, self.tcp_site]
        jacp, jacr = sim.batch.jac(np.full(sim.num_envs, self.hand_body), tcp)
        jac = np.concatenate([jacp[:, :, self.arm_dadr], jacr[:, :, self.arm_dadr]], axis=1)
        rot = self.tcp_mat()
        want = np.broadcast_to(self.home_rot, rot.shape) if yaw is None else rot_z(yaw) @ self.home_rot
        rot_err = orientation_error(rot, want)
        # Workspace limits on the commanded TCP (as a real arm's Cartesian controller has): the
        # hand cannot be driven into the table, so "down" never winds up a target below it.
        step = np.clip(tcp + delta * self.max_ee_step, TCP_WORKSPACE[0], TCP_WORKSPACE[1]) - tcp
        err = np.concatenate([step, np.clip(rot_err, -self.max_ee_rot_step, self.max_ee_rot_step)], axis=1)
        return dls_step(jac, err, self.ik_damping)

    # ------------------------------------------------------------------ observation
    def observe(self) -> np.ndarray:
        """``agent_pos``: q (7), dq (7), gripper opening [m] (1), fingertips xyz (6), last action."""
        sim = self.sim
        q = sim.qpos[:, self.arm_qadr]
        dq = sim.qvel[:, self.arm_dadr]
        opening = sim.qpos[:, self.finger_qadr].sum(axis=1, keepdims=True)
        tips = sim.site_xpos[:, self.fingertip_sites].reshape(sim.num_envs, 6)
        return np.concatenate([q, dq, opening, tips, self.last_action], axis=1)

    def tcp_pos(self) -> np.ndarray:
        return self.sim.site_xpos[:, self.tcp_site]

    def tcp_mat(self) -> np.ndarray:
        return self.sim.site_xmat[:, self.tcp_site].reshape(-1, 3, 3)


def orientation_error(r_cur: np.ndarray, r_des: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vector (world frame) that takes ``r_cur`` towards ``r_des``, small-angle."""
    # = 0.5 * sum_i cross(r_cur[:, :, i], r_des[:, :, i]), as the axial part of r_cur @ r_des^T
    # (one matmul instead of three np.cross calls: the deployment loop's IK is latency-bound).
    m = r_cur @ np.swapaxes(r_des, 1, 2)
    return 0.5 * np.stack([m[:, 1, 2] - m[:, 2, 1], m[:, 2, 0] - m[:, 0, 2], m[:, 0, 1] - m[:, 1, 0]], axis=1)


def rot_z(yaw: np.ndarray) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    out = np.zeros((len(yaw), 3, 3))
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1], out[:, 2, 2] = c, -s, s, c, 1.0
    return out


def _home_tcp_rot(model) -> np.ndarray:
    data = mujoco.MjData(model)
    data.qpos[[model.jnt_qposadr[model.joint(n).id] for n in JOINT_NAMES]] = HOME_QPOS
    mujoco.mj_kinematics(model, data)
    return data.site("tcp").xmat.reshape(3, 3).copy()


def dls_step(jac: np.ndarray, err: np.ndarray, damping: float) -> np.ndarray:
    """Batched damped least squares: ``J^T (J J^T + lambda^2 I)^-1 e``."""
    jjt = jac @ np.swapaxes(jac, 1, 2)
    jjt[:, np.arange(jjt.shape[1]), np.arange(jjt.shape[1])] += damping**2
    return (np.swapaxes(jac, 1, 2) @ np.linalg.solve(jjt, err[..., None]))[..., 0]


def quat_canonical(quat: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) with w >= 0 (q and -q are the same rotation)."""
    return np.where(quat[..., :1] < 0, -quat, quat)


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """(N,) yaw angles -> (N, 4) quaternions about world z."""
    half = 0.5 * np.asarray(yaw)
    return np.stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], axis=-1)


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 4) quaternions (w, x, y, z)."""
    out = np.empty((mat.shape[0], 4))
    for i in range(mat.shape[0]):  # only used off the hot path (experts, adapters)
        mujoco.mju_mat2Quat(out[i], mat[i].reshape(9))
    return out
