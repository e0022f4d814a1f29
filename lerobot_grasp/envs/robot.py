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

Motion limits, as on the real arm.  In every mode the action first becomes a *desired* joint
target; the controller then moves the servo setpoint towards it under the published Panda limits
(:data:`~lerobot_grasp.envs.scene.JOINT_VEL_LIMIT`, ``JOINT_ACC_LIMIT``): the setpoint velocity is
at most ``joint_speed_scale`` x the velocity limit, changes by at most ``joint_acc_scale`` x the
acceleration limit per second between control steps, and brakes in time for an absolute target
(``joint_pos``) and for the joint position limits (a discrete braking curve), which is what
libfranka's rate limiter asks of a commanded trajectory.  The setpoint is integrated by MuJoCo at
every physics step (``intvelocity`` actuators: ``ctrl`` is the setpoint velocity), so it is a
continuous ramp, and the overdamped servo that follows a ramp never moves faster than the ramp:
the measured joint velocity stays under the published limits at every physics step, whatever the
action sequence (``tests/test_joint_limits.py``; figures in docs/GRASP_CUBE.md).
"""

from __future__ import annotations

import mujoco
import numpy as np

from lerobot_grasp.envs.engine import BatchedSim
from lerobot_grasp.envs.names import Layout, action_names, robot_layout
from lerobot_grasp.envs.table_wall import TableWall
from lerobot_grasp.envs.scene import (
    ARM_KP,
    ARM_KV,
    FINGER_JOINT_NAMES,
    FINGER_RANGE,
    HOME_QPOS,
    JOINT_ACC_LIMIT,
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
#: Default Cartesian step per control step at ``|action| = 1``: TCP [m] and rotation / yaw [rad].
MAX_EE_STEP, MAX_EE_ROT_STEP = 0.02, 0.1
#: Hand yaw range of ``ee_delta_pos_yaw`` around the home yaw [rad] (a cube is 90-degree symmetric).
MAX_YAW = 1.6
#: Default share of the published velocity limit the setpoint may use: the servo tracks a ramp
#: without overshoot in theory; the measured margin under coupled, adversarial motion is in
#: ``tests/test_joint_limits.py``.
DEFAULT_JOINT_SPEED_SCALE = 0.9


def profile_velocity(
    dist: np.ndarray, v_prev: np.ndarray, v_max: np.ndarray, a_max: np.ndarray, dt: float, brake: bool
) -> np.ndarray:
    """Next setpoint velocity towards ``dist`` (rad, per joint) under velocity/acceleration limits.

    ``brake``: ``dist`` is the distance to an absolute target, which the setpoint must reach
    without overshoot (discrete braking curve: the fastest velocity from which decelerating by
    ``a_max * dt`` per step still stops within ``dist``); otherwise ``dist`` is this step's
    requested increment (a velocity command).
    """
    v_req = dist / dt
    if brake:
        v_brake = a_max * dt * (np.sqrt(0.25 + 2.0 * np.abs(dist) / (a_max * dt * dt)) - 0.5)
        v_req = np.sign(dist) * np.minimum(np.abs(v_req), v_brake)
    v = np.clip(v_req, -v_max, v_max)
    return np.clip(v, v_prev - a_max * dt, v_prev + a_max * dt)


def limit_braking(target_q: np.ndarray, v: np.ndarray, a_max: np.ndarray, dt: float) -> np.ndarray:
    """Cap velocities ``v`` so that the setpoint at ``target_q`` can still stop inside the joint limits."""
    room_up = np.maximum(JOINT_UPPER - target_q, 0.0)
    room_dn = np.maximum(target_q - JOINT_LOWER, 0.0)
    cap_up = a_max * dt * (np.sqrt(0.25 + 2.0 * room_up / (a_max * dt * dt)) - 0.5)
    cap_dn = a_max * dt * (np.sqrt(0.25 + 2.0 * room_dn / (a_max * dt * dt)) - 0.5)
    return np.clip(v, -cap_dn, cap_up)


def action_dim(action_mode: str) -> int:
    if action_mode not in ACTION_MODES:
        raise ValueError(f"unknown action_mode {action_mode!r}; choose one of {ACTION_MODES}")
    return len(action_names(action_mode))


def robot_state_dim(action_mode: str) -> int:
    """Length of ``agent_pos``: q (7), dq (7), gripper opening (1), fingertips (6), last action."""
    return robot_layout(action_mode).dim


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
        joint_speed_scale: float = DEFAULT_JOINT_SPEED_SCALE,
        joint_acc_scale: float = 1.0,
        max_ee_step: float = MAX_EE_STEP,
        max_ee_rot_step: float = MAX_EE_ROT_STEP,
        ik_damping: float = 0.05,
    ) -> None:
        self.sim = sim
        self.action_mode = action_mode
        self.action_dim = action_dim(action_mode)
        #: What :meth:`observe` writes (``agent_pos``), in order: :func:`~lerobot_grasp.envs.names.robot_layout`.
        self.obs_layout: Layout = robot_layout(action_mode)
        self.control_dt = control_dt
        if not 0 < joint_speed_scale <= 1 or not 0 < joint_acc_scale <= 1:
            raise ValueError(
                f"joint_speed_scale and joint_acc_scale must be in (0, 1] (shares of the Panda's published "
                f"limits), got {joint_speed_scale} and {joint_acc_scale}"
            )
        #: Setpoint velocity [rad/s] and acceleration [rad/s^2] limits per arm joint.
        self.v_max = JOINT_VEL_LIMIT * joint_speed_scale
        self.a_max = JOINT_ACC_LIMIT * joint_acc_scale
        self.max_joint_step = self.v_max * control_dt
        #: Largest setpoint lead over the joint (see :meth:`_commit`) [rad].
        self.max_lead = ARM_KV / ARM_KP * self.v_max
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
        #: Virtual wall over the table for joint-space modes (the Cartesian ones have TCP_WORKSPACE).
        self.wall = TableWall(m) if action_mode in ("joint_pos", "joint_vel") else None
        n = sim.num_envs
        #: Arm servo setpoint at the end of the current control step (N, 7), its velocity (N, 7),
        #: and the gripper target per finger (N,).
        self.arm_target = np.tile(HOME_QPOS, (n, 1))
        self.arm_vel = np.zeros((n, 7))
        self.gripper_target = np.full(n, FINGER_RANGE[1])
        #: TCP orientation at the home pose (held by ``ee_delta_pos``).
        self.home_rot = _home_tcp_rot(sim.model)
        #: Commanded hand yaw of ``ee_delta_pos_yaw`` (relative to home).
        self.yaw_target = np.zeros(n)
        #: Per env, how much of the last Cartesian command pushed into the workspace walls
        #: (0..~1.7; 0 in the modes without a TCP workspace: joint_pos, joint_vel, ee_delta).
        self.wall_push = np.zeros(n)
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
        self.hold(ids, arm_qpos, finger_opening)
        self.yaw_target[ids] = 0.0
        self.wall_push[ids] = 0.0
        self.last_action[ids] = self.rest_action(arm_qpos, finger_opening)

    def hold(self, ids: np.ndarray, arm_qpos: np.ndarray, finger_opening: np.ndarray) -> None:
        """Make the servos of envs ``ids`` hold ``arm_qpos`` / ``finger_opening`` from now on, at rest
        (setpoint = target, zero setpoint velocity): after a reset, or to re-anchor the controller
        on a measured state (deploy)."""
        self.arm_target[ids] = arm_qpos
        self.arm_vel[ids] = 0.0
        self.gripper_target[ids] = finger_opening
        self.sim.act[np.ix_(ids, np.arange(7))] = arm_qpos
        self._write_ctrl(ids)

    @property
    def gripper_command(self) -> np.ndarray:
        """The gripper target per finger [m] of every env (N,), read-only: set it with
        :meth:`set_gripper`, :meth:`hold` or :meth:`track`."""
        view = self.gripper_target.view()
        view.flags.writeable = False
        return view

    def set_gripper(self, ids: np.ndarray, finger_opening: np.ndarray) -> None:
        """Command the gripper of envs ``ids`` (per-finger opening [m])."""
        self.gripper_target[ids] = finger_opening
        self._write_ctrl(ids)

    def track(self, q_target: np.ndarray, finger_opening: np.ndarray, dt: float, ids: np.ndarray | None = None) -> None:
        """Move the setpoint towards absolute joint targets over the next ``dt`` seconds, under the
        same velocity/acceleration limits and braking as ``joint_pos`` actions (what a position
        command stream on the real arm's joint interface gets: the sim bridge uses it)."""
        sel = slice(None) if ids is None else ids
        v = profile_velocity(q_target - self.arm_target[sel], self.arm_vel[sel], self.v_max, self.a_max, dt, brake=True)
        v = limit_braking(self.arm_target[sel], v, self.a_max, dt)
        sim = self.sim
        self._commit(self.arm_target[sel] + v * dt, v, sim.qpos[sel][:, self.arm_qadr], sim.qvel[sel][:, self.arm_dadr], ids, dt)
        self.gripper_target[sel] = finger_opening
        self._write_ctrl(ids, dt)

    def rest_action(self, arm_qpos: np.ndarray, finger_opening: np.ndarray) -> np.ndarray:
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
        absolute = self.action_mode == "joint_pos"
        if not absolute:  # no wind-up when the arm is blocked
            # Shrink the lead as a whole (not per joint), so the commanded direction is kept.
            step = np.clip(desired - self.arm_target, -self.max_joint_step, self.max_joint_step)
            lead = self.arm_target + step - q
            worst = np.abs(lead).max(axis=1, keepdims=True)
            desired = q + lead * np.minimum(1.0, MAX_TARGET_LEAD[self.action_mode] / np.maximum(worst, 1e-12))
        dt = self.control_dt
        v = profile_velocity(desired - self.arm_target, self.arm_vel, self.v_max, self.a_max, dt, brake=absolute)
        v = limit_braking(self.arm_target, v, self.a_max, dt)
        if self.wall is not None:  # joint-space commands: no setpoint into the table
            fingers = sim.qpos[:, self.finger_qadr].mean(axis=1)
            # Both the setpoint and the lagging measured arm, moved the same way, must stay above.
            ok = self.wall.allowed(self.arm_target + v * dt, self.arm_target, fingers)
            ok &= self.wall.allowed(q + v * dt, q, fingers)
            v = np.where(ok[:, None], v, 0.0)
        self._commit(self.arm_target + v * dt, v, q, sim.qvel[:, self.arm_dadr], None)
        lo, hi = FINGER_RANGE
        self.gripper_target = lo + (action[:, -1] + 1.0) * 0.5 * (hi - lo)
        self.last_action[:] = action
        self._write_ctrl(None)

    def _commit(self, target, v, q, dq, ids, dt=None) -> None:
        """Store the new setpoint, capped at ``max_lead`` from where the joints will be.

        The servo drives a joint towards the velocity ``kp / kv * (setpoint - q)``; capping the lead
        at ``kv / kp * v_max`` therefore caps that velocity at ``v_max`` in every situation, also
        when the arm was blocked (table, cube, torque limit) and catches up, which a free-running
        setpoint would turn into a burst over the limit.  The cap is measured from the joints'
        position one control step ahead (``q + dq * dt``), so in free motion it never binds.
        """
        sel = slice(None) if ids is None else ids
        dt = self.control_dt if dt is None else dt
        ahead = q + dq * dt
        capped = np.clip(target, ahead - self.max_lead, ahead + self.max_lead)
        capped = np.clip(capped, JOINT_LOWER, JOINT_UPPER)
        self.arm_vel[sel] = np.where(capped == target, v, (capped - self.arm_target[sel]) / dt)
        self.arm_target[sel] = capped

    def _write_ctrl(self, ids: np.ndarray | None, dt: float | None = None) -> None:
        """Setpoint velocity that brings the integrated setpoint (``act``) to ``arm_target`` in ``dt``."""
        sel = slice(None) if ids is None else ids
        dt = self.control_dt if dt is None else dt
        act = self.sim.act[sel, :7]
        self.sim.ctrl[sel, :7] = np.clip((self.arm_target[sel] - act) / dt, -JOINT_VEL_LIMIT, JOINT_VEL_LIMIT)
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
        want = delta * self.max_ee_step
        step = np.clip(tcp + want, TCP_WORKSPACE[0], TCP_WORKSPACE[1]) - tcp
        # The share of the command the workspace clamp removed (0: none, 1: a full-scale step into a
        # wall): tasks may penalise it, or pushing into the table is free and exploration dies there.
        self.wall_push = np.sqrt(np.einsum("ni,ni->n", want - step, want - step)) / self.max_ee_step
        err = np.concatenate([step, np.clip(rot_err, -self.max_ee_rot_step, self.max_ee_rot_step)], axis=1)
        return dls_step(jac, err, self.ik_damping)

    # ------------------------------------------------------------------ observation
    def observe(self) -> np.ndarray:
        """``agent_pos`` in ``obs_layout`` order: q (7), dq (7), gripper opening [m] (1), fingertips xyz (6), last action."""
        sim = self.sim
        q = sim.qpos[:, self.arm_qadr]
        dq = sim.qvel[:, self.arm_dadr]
        opening = sim.qpos[:, self.finger_qadr].sum(axis=1, keepdims=True)
        tips = sim.site_xpos[:, self.fingertip_sites].reshape(sim.num_envs, 6)
        return self.obs_layout.join(q, dq, opening, tips, self.last_action)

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
