"""Scripted StackBlocks expert: pick the active block, carry it above its target, lower, release.

It reads only the policy's observation (``observation.state`` and
``observation.environment_state``) and emits ``ee_delta_pos_yaw`` actions (5-D), the action mode
the PPO preset uses, so it runs inside ``lerobot-eval``, the recorder and -- as a teacher -- inside
PPO (``lerobot-grasp-train --expert=stack_expert``).

It is *stateless*: the action is a function of the current observation only (which block is
active, whether it is grasped, where it is relative to the hand and to its target).  So it acts
sensibly from any state, including the intermediate-stage resets and states a learning policy
visits (what an expert queried for DAgger-style supervision needs), and it retries by itself when
a grasp misses or a block drops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lerobot_grasp.envs.names import robot_layout
from lerobot_grasp.envs.robot import MAX_EE_ROT_STEP, MAX_EE_STEP, MAX_YAW
from lerobot_grasp.envs.scene import HOME_QPOS, JOINT_LOWER, JOINT_UPPER
from lerobot_grasp.envs.tasks.stack_blocks import BLOCKS, StackBlocksConfig, StackBlocksTask
from lerobot_grasp.policies.experts.grasp_cube_expert import cube_yaw, grasp_yaw
from lerobot_grasp.envs.ik import BatchedIK

# Where it reads agent_pos (in its action mode, ee_delta_pos_yaw) and environment_state.
_STATE = robot_layout("ee_delta_pos_yaw")
Q, GRIP, Q7 = _STATE.slice("joint.pos"), _STATE.index("gripper.opening"), _STATE.index("joint7.pos")
PREV_GRIP = _STATE.index("prev_action.gripper.pos")
_ENV = StackBlocksTask.env_layout
BLOCK_POS = [_ENV.slice(f"{b}.pos") for b in BLOCKS]
BLOCK_QUAT = [_ENV.slice(f"{b}.quat") for b in BLOCKS]
A_REL_TCP, A_REL_TARGET = _ENV.slice("active_minus_tcp"), _ENV.slice("active_minus_target")
A_ONEHOT, A_GRASPED = _ENV.slice("active.onehot"), _ENV.index("active.grasped")


@dataclass
class StackExpertParams:
    approach_height: float = 0.08  # m, TCP above the block before descending
    safe_height: float = 0.08  # m, TCP above the active block's target before moving sideways
    hover_clearance: float = 0.04  # m, block above its target before lowering
    travel_clearance: float = 0.03  # m, block bottom above the target top before moving sideways
    release_height: float = 0.006  # m, open when the block is this close above its target
    align_tol: float = 0.006  # m, block over its target (xy) before lowering
    reach_tol: float = 0.008  # m, TCP over the block (xy) before descending
    grasp_tol: float = 0.008  # m, TCP at the block centre -> close
    yaw_tol: float = 0.06  # rad
    open_width: float = 0.07  # m, finger opening needed before descending onto a block
    block_size: float = StackBlocksConfig.block_size  # m (the env's default)
    hold_dist: float = 0.02  # m, block centre within this of the TCP when held
    hand_clearance: float = 0.035  # m, a neighbour whose top is this far above the grasped block's
    #: centre can touch the hand's underside (4.8 cm above the TCP)
    hand_reach: float = 0.15  # m, the hand's half-length (10 cm) + half a block + margin
    #: action = gain * error / max_ee_step (clipped to [-1, 1]).  0.5: the servo follows its
    #: setpoint with a 0.1 s lag (2.5 control steps) under the Panda's acceleration limits, and a
    #: full-gain step on the measured error overshoots the 6 mm alignment tolerance back and
    #: forth (level 2: 0/16 at gain 1.0, 16/16 at 0.5, 11/16 at 0.6; check in
    #: tests/test_stack_blocks.py::test_expert_solves_each_level).
    gain: float = 0.5
    max_ee_step: float = MAX_EE_STEP  # m, the controller's TCP step at |action| = 1
    max_rot_step: float = MAX_EE_ROT_STEP  # rad, the controller's yaw step at |action| = 1
    yaw_gain: float = 0.3  # below 1: the hand's yaw lags the command, full gain overshoots
    #: The wrist servo turns the hand by at most ~0.04 rad per step; commanding more winds up the
    #: controller's yaw target (which the observation does not show) and overshoots.
    max_yaw_action: float = 0.35


class StackBlocksExpert:
    """Batched stateless controller; ``act(agent_pos, env_state) -> (N, 5) ee_delta_pos_yaw``."""

    def __init__(self, params: StackExpertParams | None = None) -> None:
        self.p = params or StackExpertParams()
        self.ik = BatchedIK()
        _, home_rot = self.ik.tcp_pose(HOME_QPOS[None])
        self.home_x = home_rot[0, :, 0]  # hand x axis at home (world), for the yaw measurement
        #: Direction (world yaw) of the hand's finger axis (its long side) at home.
        self.home_finger_angle = float(np.arctan2(home_rot[0, 1, 1], home_rot[0, 0, 1]))

    def reset(self, env_ids=None) -> None:
        """Nothing to reset (stateless); kept for the policy interface."""

    def hand_yaw(self, q: np.ndarray) -> np.ndarray:
        """Hand yaw relative to home [rad] (the quantity ``ee_delta_pos_yaw`` commands)."""
        _, rot = self.ik.tcp_pose(q)
        x = rot[:, :, 0]
        home = np.arctan2(self.home_x[1], self.home_x[0])
        return (np.arctan2(x[:, 1], x[:, 0]) - home + np.pi) % (2 * np.pi) - np.pi

    def _grasp_yaw(self, env_state, active, a, quat, yaw, q7) -> np.ndarray:
        """Hand yaw for grasping the active block: one of its four face-aligned yaws; if a tower
        stands within the hand's reach, one whose finger axis (the hand's long side, 20 cm) points
        across the direction to it (the hand would hit it); then the one turning the hand least,
        keeping the wrist joint away from its limits."""
        p = self.p
        n = len(a)
        base = grasp_yaw(cube_yaw(quat))
        cands = base[:, None] + np.array([0.0, -np.pi / 2, np.pi / 2])[None]
        others = np.stack([env_state[:, sl] for sl in BLOCK_POS], axis=1)
        d = others[:, :, :2] - a[:, None, :2]
        dist = np.linalg.norm(d, axis=2)
        # Only blocks that reach above the hand's underside at the grasp (~5 cm above the TCP),
        # i.e. a tower, and within reach of the hand's half-length, are in the way.
        in_way = (others[:, :, 2] + p.block_size / 2 > a[:, None, 2] + p.hand_clearance) & (dist < p.hand_reach)
        in_way[np.arange(n), active] = False
        dist = np.where(in_way, dist, np.inf)
        near = d[np.arange(n), np.argmin(dist, axis=1)]
        ang = np.arctan2(near[:, 1], near[:, 0])
        across = np.abs(np.cos(self.home_finger_angle + cands - ang[:, None])) <= 0.5
        # Across when something is in the way (within 60 degrees of perpendicular), then the least
        # rotation from now.
        cost = (in_way.any(axis=1)[:, None] & ~across) + 0.1 * np.abs(cands - yaw[:, None])
        # The wrist (joint 7) turns the hand: keep it clear of its limits (the yaw IK then fails).
        q7_pred = q7[:, None] - (cands - yaw[:, None])
        wrist_ok = (q7_pred > JOINT_LOWER[6] + 0.35) & (q7_pred < JOINT_UPPER[6] - 0.35)
        cost = cost + 2.0 * ~wrist_ok
        cost = np.where(np.abs(cands) <= MAX_YAW, cost, np.inf)
        return cands[np.arange(n), np.argmin(cost, axis=1)]

    def act(self, agent_pos: np.ndarray, env_state: np.ndarray) -> np.ndarray:
        p = self.p
        n = len(agent_pos)
        onehot = env_state[:, A_ONEHOT]
        done = onehot[:, 2] > 0.5
        active = np.where(onehot[:, 1] > 0.5, 2, 1)  # green = 1, blue = 2
        rows = np.arange(n)
        a = np.stack([env_state[:, sl] for sl in BLOCK_POS], axis=1)[rows, active]
        quat = np.stack([env_state[:, sl] for sl in BLOCK_QUAT], axis=1)[rows, active]
        tcp = a - env_state[:, A_REL_TCP]
        target = a - env_state[:, A_REL_TARGET]
        opening = agent_pos[:, GRIP]
        # Holding: the env's force-based flag, or fingers closed to the block's width with the
        # block between them (the force flag can flicker while the hand accelerates).
        between = np.linalg.norm(a - tcp, axis=1) < p.hold_dist
        width_ok = (opening > p.block_size - 0.012) & (opening < p.block_size + 0.006)
        grasped = (env_state[:, A_GRASPED] > 0.5) | (between & width_ok & (agent_pos[:, PREV_GRIP] < 0))
        yaw = self.hand_yaw(agent_pos[:, Q])

        goal = tcp.copy()
        grip = np.ones(n)
        yaw_des = yaw.copy()
        z = np.array([0.0, 0.0, 1.0])
        d_xy_target = np.linalg.norm(a[:, :2] - target[:, :2], axis=1)
        placed = (d_xy_target < 2 * p.align_tol) & (np.abs(a[:, 2] - target[:, 2]) < 2 * p.release_height)

        # 1. Carrying the active block: up, over the target, down, open.
        hold = tcp - a  # TCP relative to the held block
        aligned = d_xy_target < p.align_tol
        high_enough = a[:, 2] >= target[:, 2] + p.travel_clearance
        block_goal = np.where(
            aligned[:, None],
            target,
            np.where(high_enough[:, None], target + z * p.hover_clearance,
                     np.column_stack([a[:, :2], np.maximum(a[:, 2], target[:, 2] + p.hover_clearance)])),
        )
        lowering = aligned & (a[:, 2] - target[:, 2] < p.release_height)
        carry = grasped & ~done
        goal = np.where(carry[:, None], block_goal + hold, goal)
        grip = np.where(carry, np.where(lowering, 1.0, -1.0), grip)

        # 2. Released on its target (pads still near): open and move straight up.
        leaving = ~grasped & ~done & placed
        goal = np.where(leaving[:, None], tcp + z * 0.05, goal)

        # 3. Approach the active block: (rise clear of the tower,) above it aligned in yaw, then
        #    down, then close.  Fingers not yet open (just released, or a missed grasp): open
        #    and rise in place first, so the hand never drags a block sideways.
        approach = ~grasped & ~done & ~placed
        want_yaw = self._grasp_yaw(env_state, active, a, quat, yaw, agent_pos[:, Q7])
        yaw_ok = np.abs(want_yaw - yaw) < p.yaw_tol
        d_xy = np.linalg.norm(tcp[:, :2] - a[:, :2], axis=1)
        above = a + z * p.approach_height
        at_block = np.linalg.norm(tcp - a, axis=1) < p.grasp_tol
        low = tcp[:, 2] < a[:, 2] + p.approach_height - 0.03
        fingers_open = opening > p.open_width
        descend = ((d_xy < p.reach_tol) & yaw_ok & fingers_open) | ((d_xy < 2 * p.reach_tol) & low)
        # Far from the block: travel at a safe height (rising in place first when below it).
        safe_z = target[:, 2] + p.safe_height
        far = ~descend & (d_xy > 0.02)
        travel = np.where((tcp[:, 2] < safe_z - 0.03)[:, None], np.column_stack([tcp[:, :2], safe_z]),
                          np.column_stack([a[:, :2], safe_z]))
        a_goal = np.where(descend[:, None], a, above)
        a_goal = np.where(far[:, None], travel, a_goal)
        stuck = ~descend & ~fingers_open & ~at_block
        a_goal = np.where(stuck[:, None], tcp + z * 0.02, a_goal)
        goal = np.where(approach[:, None], a_goal, goal)
        closing = approach & at_block
        grip = np.where(approach, np.where(closing, -1.0, 1.0), grip)
        yaw_des = np.where(approach & ~low, want_yaw, yaw_des)

        # 4. Tower complete: open and move up.
        goal = np.where(done[:, None], np.column_stack([tcp[:, :2], np.maximum(tcp[:, 2], target[:, 2] + 0.1)]), goal)

        action = np.empty((n, 5), dtype=np.float32)
        action[:, :3] = np.clip(p.gain * (goal - tcp) / p.max_ee_step, -1.0, 1.0)
        action[:, 3] = np.clip(p.yaw_gain * (yaw_des - yaw) / p.max_rot_step, -p.max_yaw_action, p.max_yaw_action)
        action[:, 4] = grip
        return action
