"""The last line before the robot: every joint command passes through :class:`SafetyFilter`.

Guarantees, whatever the policy or the inputs do (``tests/test_deploy_safety.py`` tries random,
adversarial and NaN inputs):

* every arm command lies within the published joint limits shrunk by ``joint_margin``;
* consecutive arm commands differ by at most ``velocity_scale`` x the joint velocity limit x the
  tick period, per joint (the command itself can never ask for more than the arm can do);
* the gripper command lies in 0..0.04 m per finger;
* nothing non-finite is ever sent: a NaN/inf target (or stale data -- the runner's watchdog)
  makes the filter *hold*: it steers, rate-limited, to the last measured position and stays.

Optional exponential smoothing (``smoothing`` in [0, 1)) removes the steps of a jerky policy.
"""

from __future__ import annotations

import numpy as np

from lerobot_grasp.deploy.config import SafetyConfig
from lerobot_grasp.envs.scene import FINGER_RANGE, JOINT_LOWER, JOINT_UPPER, JOINT_VEL_LIMIT


class SafetyFilter:
    def __init__(self, cfg: SafetyConfig, tick_dt: float) -> None:
        if not 0.0 <= cfg.smoothing < 1.0:
            raise ValueError(f"safety.smoothing must be in [0, 1), got {cfg.smoothing}")
        if not 0.0 < cfg.velocity_scale <= 1.0:
            raise ValueError(f"safety.velocity_scale must be in (0, 1] (a fraction of the published limits), got {cfg.velocity_scale}")
        if not 0.0 <= cfg.joint_margin < 0.2:
            raise ValueError(f"safety.joint_margin must be in [0, 0.2) rad, got {cfg.joint_margin}")
        self.cfg = cfg
        self.lower = JOINT_LOWER + cfg.joint_margin
        self.upper = JOINT_UPPER - cfg.joint_margin
        self.max_step = JOINT_VEL_LIMIT * cfg.velocity_scale * tick_dt
        self.last_arm: np.ndarray | None = None
        self.last_gripper: float = FINGER_RANGE[1]
        self.hold_q: np.ndarray | None = None
        self.holds = 0
        self.clamped = 0

    def start(self, q_measured: np.ndarray, gripper_measured: float) -> None:
        q = np.asarray(q_measured, dtype=float)
        if q.shape != (7,) or not np.all(np.isfinite(q)):
            raise ValueError(f"cannot start the safety filter from a non-finite joint state {q}")
        self.last_arm = np.clip(q, self.lower, self.upper)
        self.hold_q = self.last_arm.copy()
        g = float(gripper_measured)
        self.last_gripper = float(np.clip(g if np.isfinite(g) else FINGER_RANGE[1], *FINGER_RANGE))

    @property
    def started(self) -> bool:
        return self.last_arm is not None

    def __call__(self, arm_target, gripper_target, fresh: bool, q_measured=None) -> tuple[np.ndarray, float, bool]:
        """Filter one tick's command; returns ``(arm, gripper, held)``."""
        if self.last_arm is None:
            raise RuntimeError("SafetyFilter.start(q) must be called with the measured joints first")
        arm = np.asarray(arm_target, dtype=float).reshape(-1)
        ok = fresh and arm.shape == (7,) and bool(np.all(np.isfinite(arm)))
        if fresh and q_measured is not None:
            qm = np.asarray(q_measured, dtype=float)
            if qm.shape == (7,) and np.all(np.isfinite(qm)):
                self.hold_q = np.clip(qm, self.lower, self.upper)
        if ok:
            goal = arm
            if self.cfg.smoothing > 0:
                goal = self.cfg.smoothing * self.last_arm + (1.0 - self.cfg.smoothing) * goal
        else:
            goal = self.hold_q
            self.holds += 1
        bounded = np.clip(goal, self.lower, self.upper)
        step = np.clip(bounded - self.last_arm, -self.max_step, self.max_step)
        if ok and not np.allclose(self.last_arm + step, goal):
            self.clamped += 1
        out = np.clip(self.last_arm + step, self.lower, self.upper)
        g = float(np.asarray(gripper_target, dtype=float).reshape(-1)[0]) if np.size(gripper_target) else np.nan
        if ok and np.isfinite(g):
            self.last_gripper = float(np.clip(g, *FINGER_RANGE))
        self.last_arm = out
        return out.copy(), self.last_gripper, not ok
