"""StackBlocks: stack a red, a green and a blue 5 cm block into a tower (red at the bottom).

The specification's exercise (an arm, three coloured blocks, a curriculum pick 1 -> stack 2 ->
stack 3), batch-first for MuJoCo like :mod:`lerobot_grasp.envs.tasks.grasp_cube`.  Everything a
user may tune is in :class:`StackBlocksConfig`.

Frames and units: world = robot base frame, table top at z = 0, metres, radians, newtons.

Fixed order: red is the base (it stays where it starts), green goes on red, blue on green.
The *active* block is the next one to place: green until green rests on red, then blue.

Definitions (all evaluated every control step):

* ``is_grasped`` (of a block): both finger pads squeeze it with more than
  ``grasp_threshold * grasp_force_scale`` newtons along the closing direction (as GraspCube).
* ``on(upper, lower)``: ``upper``'s centre within ``stack_xy_tol`` of ``lower``'s in xy, and
  ``upper.z - lower.z`` within ``stack_z_tol`` of the block size (so it rests on its top face).
* ``released`` (of a block): no pad touches it (contact-sensor force below ``release_force``).
* ``num_stacked``: height of the correctly ordered, released tower: 1 (red alone), 2 (green on
  red, released), 3 (blue on green on red, both released).
* ``still``: every tower block moves slower than ``still_speed`` (m/s).

Success per curriculum level (``info["is_success"]``, latched once reached):

* level 0 (pick 1): the green block grasped with its centre at least ``lift_height`` above its
  resting height, for ``success_hold_steps`` consecutive steps;
* level 1 (stack 2): ``num_stacked >= 2``, green still, and no pad touching any block, for
  ``success_hold_steps`` consecutive steps;
* level 2 (stack 3): ``num_stacked == 3``, the tower still and no pad touching any block, for
  ``success_hold_steps`` consecutive steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_grasp.envs import rng
from lerobot_grasp.envs.engine import BatchedSim
from lerobot_grasp.envs.ik import BatchedIK
from lerobot_grasp.envs.names import Layout
from lerobot_grasp.envs.robot import PandaController, quat_canonical, yaw_quat
from lerobot_grasp.envs.scene import FINGER_RANGE, HOME_QPOS, ObjectSpec, SceneSpec
from lerobot_grasp.envs.tasks.base import Task, TaskConfig, squeeze_forces

TASK_DESCRIPTION = "Stack the green block on the red block, then the blue block on the green block."
BLOCKS = ("red", "green", "blue")
BLOCK_RGBA = ((0.85, 0.15, 0.12, 1.0), (0.15, 0.7, 0.2, 1.0), (0.15, 0.3, 0.9, 1.0))
RED, GREEN, BLUE = 0, 1, 2
#: Reset stages: 0 all blocks on the table; 1 green in the gripper above red; 2 green on red;
#: 3 blue in the gripper above green-on-red.
STAGES = ("table", "green_held", "green_stacked", "blue_held")
#: Intermediate stages a level may start from (the stages before its own goal).
LEVEL_STAGES = {0: (), 1: (1,), 2: (1, 2, 3)}

# ----------------------------------------------------------------------------- configuration


@dataclass
class StackLevel:
    """One curriculum level: the goal is ``index + 1`` blocks (0: lift one, 1: two, 2: three)."""

    pos_range: float = 0.03  # xy jitter of each block around its slot, uniform in [-r, r] [m]
    rot_range: float = 0.25  # block yaw, uniform in [-r, r] [rad]
    #: Fraction of episodes (with ``intermediate_starts``) that start from an intermediate stage
    #: (uniformly one of ``LEVEL_STAGES[level]``) instead of all blocks on the table.
    intermediate_fraction: float = 0.0


def default_stack_levels() -> list[StackLevel]:
    return [
        StackLevel(pos_range=0.02, rot_range=0.0),
        StackLevel(pos_range=0.03, rot_range=0.25, intermediate_fraction=0.5),
        StackLevel(pos_range=0.03, rot_range=0.25, intermediate_fraction=0.6),
    ]


@dataclass
class StackRewardConfig:
    """Staged dense reward: sub-task terms for the active block plus a bonus per stacked block.

    Sub-task terms (each in [0, weight]) of the active block: reach (TCP to block), grasp, lift
    (to clear its target), carry (to the hover point above the target), place (onto the
    target).  Once the block is above its target (or resting on it), lift and carry stay at their
    maximum, so lowering it costs nothing.  ``stack_weight`` is paid per block in the released
    tower beyond red, and ``done_weight`` when the tower is complete, released and still: every
    stage is worth more than any state of the stage before it (the sub-task terms sum to 9 < 10).
    """

    reach_weight: float = 1.0
    reach_scale: float = 5.0  # 1 - tanh(scale * d)
    grasp_weight: float = 1.0
    grasp_force_scale: float = 10.0  # N
    grasp_threshold: float = 0.1  # normalised force on each pad
    lift_weight: float = 2.0
    carry_weight: float = 2.0
    carry_scale: float = 5.0
    hover_clearance: float = 0.05  # m, hover point = target + this (above)
    place_weight: float = 3.0
    place_scale: float = 10.0
    stack_weight: float = 10.0  # per block stacked and released on the tower
    done_weight: float = 5.0  # tower complete, released, still
    action_penalty: float = 0.0  # x |action|^2 (off by default)


@dataclass
class StackBlocksConfig(TaskConfig):
    """StackBlocks' options (timing, action mode and level: :class:`TaskConfig`)."""

    episode_length_s: float = 15.0
    action_mode: str = "ee_delta_pos_yaw"
    block_size: float = 0.05  # edge length [m]
    block_mass: float = 0.1  # kg
    block_friction: float = 1.0
    #: Slot centres (xy) of the three blocks on the table; each episode assigns blocks to slots
    #: by a random permutation and jitters them by the level's ``pos_range``.
    slots: tuple[tuple[float, float], ...] = ((0.5, -0.16), (0.5, 0.0), (0.5, 0.16))
    levels: list[StackLevel] = field(default_factory=default_stack_levels)
    #: Start a fraction of episodes from intermediate stages (training); off for evaluation.
    intermediate_starts: bool = False
    held_hover_range: tuple[float, float] = (0.01, 0.06)  # m, held block's bottom above target top
    held_xy_range: float = 0.03  # m, held block's xy offset from its target
    reward: StackRewardConfig = field(default_factory=StackRewardConfig)
    lift_height: float = 0.05  # m above resting height: level 0 "lifted"
    stack_xy_tol: float = 0.02  # m
    stack_z_tol: float = 0.008  # m
    release_force: float = 0.5  # N, total pad force on a block below which it is released
    still_speed: float = 0.02  # m/s
    success_hold_steps: int = 10
    terminate_on_success: bool = False

    def validate(self) -> None:
        if len(self.levels) != 3:
            raise ValueError(f"StackBlocks has exactly 3 curriculum levels (lift 1, stack 2, stack 3), got {len(self.levels)}")
        super().validate()
        if not 0.03 <= self.block_size <= 0.07:
            raise ValueError(f"block_size must be in [0.03, 0.07] m (gripper stroke 0.08 m), got {self.block_size}")
        if self.block_mass <= 0:
            raise ValueError(f"block_mass must be positive, got {self.block_mass}")
        if len(self.slots) != 3:
            raise ValueError(f"slots must hold 3 (x, y) positions, got {len(self.slots)}")
        for lvl in self.levels:
            if lvl.pos_range < 0 or lvl.rot_range < 0:
                raise ValueError("pos_range and rot_range must be >= 0")
            if not 0.0 <= lvl.intermediate_fraction <= 1.0:
                raise ValueError(f"intermediate_fraction must be in [0, 1], got {lvl.intermediate_fraction}")
        slots = np.asarray(self.slots)
        gap = min(np.linalg.norm(slots[i] - slots[j]) for i in range(3) for j in range(i + 1, 3))
        worst = gap - 2 * np.sqrt(2) * max(lv.pos_range for lv in self.levels)
        if worst < self.block_size * np.sqrt(2):
            raise ValueError(
                f"slots {self.slots} are too close for pos_range up to {max(lv.pos_range for lv in self.levels)}: "
                "blocks could overlap; spread the slots or reduce pos_range"
            )
        if self.success_hold_steps < 1:
            raise ValueError(f"success_hold_steps must be >= 1, got {self.success_hold_steps}")


# ----------------------------------------------------------------------------- the task


class StackBlocksTask(Task):
    """Reset distribution, observation, staged reward and success of StackBlocks, batch-first."""

    description = TASK_DESCRIPTION
    #: ``environment_state`` (what :meth:`observe` writes): per block (red, green, blue) position (3),
    #: quaternion (4), position - TCP (3), position - its target (3); then the active block:
    #: position - TCP (3), position - target (3), one-hot of the active block (green, blue, none:
    #: tower complete) (3), grasped flag (1).
    env_layout = Layout(
        *[
            (f"{block}{part}", [f"{block}{prefix}.{a}" for a in axes])
            for block in BLOCKS
            for part, prefix, axes in (
                (".pos", "", "xyz"), (".quat", "", ("qw", "qx", "qy", "qz")),
                ("_minus_tcp", "_minus_tcp", "xyz"), ("_minus_target", "_minus_target", "xyz"),
            )
        ],
        ("active_minus_tcp", [f"active_minus_tcp.{a}" for a in "xyz"]),
        ("active_minus_target", [f"active_minus_target.{a}" for a in "xyz"]),
        ("active.onehot", ["active.green", "active.blue", "active.none"]),
        ("active.grasped", ["active.grasped"]),
    )
    env_state_names = env_layout.names
    env_state_dim = env_layout.dim
    #: Task arrays that ``ManipulationVectorEnv.state_dict`` saves for exact resume.
    stateful = ("hold_count", "success", "base_xy", "levels", "fresh", "fresh_held")
    #: ``lerobot-grasp-eval`` metrics: name -> info key (rate of "happened in the episode").
    eval_metrics = {
        "success": "is_success",
        "grasp": "is_grasped",
        "lift": "is_lifted",
        "stack2": "is_stacked2",
        "stack3": "is_stacked3",
    }

    def __init__(self, cfg: StackBlocksConfig) -> None:
        super().__init__(cfg)
        self.level_table = {
            k: np.array([getattr(lv, k) for lv in cfg.levels])
            for k in ("pos_range", "rot_range", "intermediate_fraction")
        }
        half = cfg.block_size / 2
        objects = [
            ObjectSpec(
                name,
                size=(half, half, half),
                mass=cfg.block_mass,
                rgba=rgba,
                friction=(cfg.block_friction, 0.01, 0.001),
                park_pos=(*cfg.slots[k], half),
            )
            for k, (name, rgba) in enumerate(zip(BLOCKS, BLOCK_RGBA))
        ]
        self.scene = SceneSpec(objects=objects, timestep=cfg.physics_dt)
        self.half = half
        self._ik = None

    # ------------------------------------------------------------------ binding to a sim
    def bind(self, sim: BatchedSim, controller: PandaController) -> None:
        super().bind(sim, controller)
        m = sim.model
        self.qadr = np.array([m.jnt_qposadr[m.joint(f"{b}_joint").id] for b in BLOCKS])
        self.dadr = np.array([m.jnt_dofadr[m.joint(f"{b}_joint").id] for b in BLOCKS])
        sensor_adr = {m.sensor(i).name: m.sensor_adr[i] for i in range(m.nsensor)}
        # (3 blocks x 2 pads x 3) indices into sensordata.
        self.pad_force_idx = np.array(
            [[np.arange(sensor_adr[f"{side}_pad_{b}"], sensor_adr[f"{side}_pad_{b}"] + 3) for side in ("left", "right")]
             for b in BLOCKS]
        ).reshape(-1)
        n = sim.num_envs
        self.hold_count = np.zeros(n, dtype=np.int64)
        self.success = np.zeros(n, dtype=bool)
        #: Where red was placed (its "target": the tower's base).
        self.base_xy = np.tile(np.asarray(self.cfg.slots[0], dtype=float), (n, 1))
        self.levels = np.full(n, self.cfg.curriculum_level, dtype=np.int64)
        #: Envs reset since the last step: contact sensors hold no data of the new episode yet
        #: (``mujoco.batch`` computes them only when stepping), so the first observation takes
        #: the grasp from the reset itself (``fresh_held``: the block placed in the hand).
        self.fresh = np.zeros(n, dtype=bool)
        self.fresh_held = np.zeros((n, 3), dtype=bool)

    # ------------------------------------------------------------------ reset
    def reset(self, ids: np.ndarray, keys: np.ndarray, episodes: np.ndarray, levels: np.ndarray) -> None:
        cfg, sim = self.cfg, self.sim
        n, h, s = len(ids), self.half, cfg.block_size
        self.levels[ids] = levels
        u = rng.uniform(keys, episodes, stream=2, num=16)
        # Slot assignment: a random permutation of the three slots per env.
        perm = np.argsort(u[:, :3], axis=1)
        slots = np.asarray(cfg.slots, dtype=float)[perm]  # (n, 3 blocks, 2)
        pos_range = self.level_table["pos_range"][levels]
        rot_range = self.level_table["rot_range"][levels]
        xy = slots + (2 * u[:, 3:9].reshape(n, 3, 2) - 1) * pos_range[:, None, None]
        yaw = (2 * u[:, 9:12] - 1) * rot_range[:, None]
        pos = np.concatenate([xy, np.full((n, 3, 1), h)], axis=2)

        # Start stage: all on the table, or (training) one of the level's intermediate stages.
        stage = np.zeros(n, dtype=np.int64)
        if cfg.intermediate_starts:
            frac = self.level_table["intermediate_fraction"][levels]
            for lv, choices in LEVEL_STAGES.items():
                sel = (levels == lv) & (u[:, 12] < frac) & (len(choices) > 0)
                if choices and sel.any():
                    pick = np.minimum((u[sel, 13] * len(choices)).astype(np.int64), len(choices) - 1)
                    stage[sel] = np.asarray(choices)[pick]
        # Stacked stages: green sits on red (small xy jitter, yaw of red +- a little).
        stacked = stage >= 2
        jitter = (2 * u[:, 14:16] - 1) * 0.004
        pos[stacked, GREEN, :2] = pos[stacked, RED, :2] + jitter[stacked]
        pos[stacked, GREEN, 2] = h + s
        yaw[stacked, GREEN] = yaw[stacked, RED]
        # Held stages: the block in the hand, above its target, aligned with the hand.
        held_block = np.where(stage == 1, GREEN, BLUE)
        held = (stage == 1) | (stage == 3)
        u2 = rng.uniform(keys, episodes, stream=4, num=3)
        below = np.where(stage == 1, RED, GREEN)
        target = pos[np.arange(n), below] + np.array([0.0, 0.0, s])
        lo, hi = cfg.held_hover_range
        held_pos = target + np.column_stack(
            [(2 * u2[:, :2] - 1) * cfg.held_xy_range, lo + (hi - lo) * u2[:, 2]]
        )
        pos[held, held_block[held]] = held_pos[held]
        yaw[held, held_block[held]] = 0.0

        for b in range(3):
            qa = self.qadr[b]
            sim.qpos[ids, qa : qa + 3] = pos[:, b]
            sim.qpos[ids, qa + 3 : qa + 7] = yaw_quat(yaw[:, b])
            sim.qvel[ids, self.dadr[b] : self.dadr[b] + 6] = 0.0
        self.base_xy[ids] = pos[:, RED, :2]

        # Robot: home with the gripper open, or holding the block (IK, fingers on the block).
        arm = np.tile(HOME_QPOS, (n, 1))
        fingers = np.full(n, FINGER_RANGE[1])
        if held.any():
            arm[held] = self._arm_for_tcp(pos[held, :][np.arange(held.sum()), held_block[held]])
            fingers[held] = h - 0.001
        self.ctl.reset(ids, arm, fingers)
        if held.any():
            self.ctl.set_gripper(ids[held], np.full(int(held.sum()), FINGER_RANGE[0]))
            self.ctl.last_action[ids[held], -1] = -1.0
        self.hold_count[ids] = 0
        self.success[ids] = False
        self.fresh[ids] = True
        self.fresh_held[ids] = False
        self.fresh_held[ids[held], held_block[held]] = True
        if held.any():  # let the grasp form (a few physics steps) before the episode starts
            hid = ids[held]
            sim.forward(hid)
            for _ in range(2):
                sim.step(hid)

    def _arm_for_tcp(self, tcp: np.ndarray) -> np.ndarray:
        """Arm joints that put the TCP at ``tcp`` pointing down at the home yaw (IK)."""
        if self._ik is None:
            self._ik = BatchedIK(iterations=30)
            _, self._home_rot = self._ik.tcp_pose(HOME_QPOS[None])
        q0 = np.tile(HOME_QPOS, (len(tcp), 1))
        return self._ik.solve(q0, tcp, np.broadcast_to(self._home_rot, (len(tcp), 3, 3)))

    # ------------------------------------------------------------------ state
    def block_pos(self) -> np.ndarray:
        """(N, 3 blocks, 3) centres."""
        return self.sim.qpos[:, self.qadr[:, None] + np.arange(3)]

    def block_quat(self) -> np.ndarray:
        return quat_canonical(self.sim.qpos[:, self.qadr[:, None] + 3 + np.arange(4)])

    def block_speed(self) -> np.ndarray:
        """(N, 3) linear speed of each block."""
        v = self.sim.qvel[:, self.dadr[:, None] + np.arange(3)]
        return np.linalg.norm(v, axis=2)

    def pad_forces(self) -> tuple[np.ndarray, np.ndarray]:
        """Per block: (N, 3, 2) squeezing force of each pad, and (N, 3) total pad force norm."""
        f = self.sim.sensordata[:, self.pad_force_idx].reshape(-1, 3, 2, 3)
        squeeze, norm = squeeze_forces(f, self.ctl.tcp_mat()[:, :, 1])
        touch = norm.sum(axis=2)
        if self.fresh.any():
            held = self.fresh_held[self.fresh]
            squeeze[self.fresh] = np.where(held[:, :, None], np.inf, 0.0)
            touch[self.fresh] = np.where(held, np.inf, 0.0)
        return squeeze, touch

    def _state(self) -> dict:
        """Geometric relations (stacked, grasped, released, targets) of the current state."""
        cfg, s = self.cfg, self.cfg.block_size
        pos = self.block_pos().copy()
        squeeze, touch = self.pad_forces()
        grasped = squeeze.min(axis=2) / cfg.reward.grasp_force_scale > cfg.reward.grasp_threshold
        released = touch < cfg.release_force

        def on(a, b):
            d_xy = np.linalg.norm(pos[:, a, :2] - pos[:, b, :2], axis=1)
            dz = pos[:, a, 2] - pos[:, b, 2]
            return (d_xy < cfg.stack_xy_tol) & (np.abs(dz - s) < cfg.stack_z_tol)

        on_gr, on_bg = on(GREEN, RED), on(BLUE, GREEN)
        red_down = np.abs(pos[:, RED, 2] - self.half) < cfg.stack_z_tol
        two = red_down & on_gr & released[:, GREEN]
        three = two & on_bg & released[:, BLUE]
        num_stacked = 1 + two.astype(np.int64) + three.astype(np.int64)
        # Targets: red -> its start spot; green -> on red; blue -> on green.
        target = np.empty_like(pos)
        target[:, RED] = np.column_stack([self.base_xy, np.full(len(pos), self.half)])
        target[:, GREEN] = pos[:, RED] + np.array([0.0, 0.0, s])
        target[:, BLUE] = pos[:, GREEN] + np.array([0.0, 0.0, s])
        active = np.where(two, BLUE, GREEN)
        idx = np.arange(len(pos))
        st = {
            "pos": pos, "target": target,
            "grasped": grasped, "released": released, "num_stacked": num_stacked,
            "on_active": np.where(two, on_bg, on_gr), "active": active, "done": three,
            "a_pos": pos[idx, active], "a_target": target[idx, active], "a_grasped": grasped[idx, active],
        }
        return st

    # ------------------------------------------------------------------ observation
    def observe(self) -> np.ndarray:
        st = self._state()
        tcp = self.ctl.tcp_pos()
        pos, target = st["pos"], st["target"]
        per_block = (pos, self.block_quat(), pos - tcp[:, None], pos - target)
        onehot = np.zeros((len(pos), 3))
        onehot[np.arange(len(pos)), np.where(st["done"], 2, st["active"] - 1)] = 1.0
        return self.env_layout.join(
            *[part[:, b] for b in range(len(BLOCKS)) for part in per_block],
            st["a_pos"] - tcp, st["a_pos"] - st["a_target"], onehot, st["a_grasped"][:, None].astype(float),
        )

    # ------------------------------------------------------------------ reward and success
    def evaluate(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        self.fresh[:] = False  # called after a step: the sensors describe the current episode
        cfg, r = self.cfg, self.cfg.reward
        st = self._state()
        tcp = self.ctl.tcp_pos()
        a, t, grasped, done = st["a_pos"], st["a_target"], st["a_grasped"], st["done"]
        d_tcp = np.linalg.norm(tcp - a, axis=1)
        d_xy = np.linalg.norm(a[:, :2] - t[:, :2], axis=1)
        d_target = np.linalg.norm(a - t, axis=1)
        hover = t + np.array([0.0, 0.0, r.hover_clearance])
        d_hover = np.linalg.norm(a - hover, axis=1)
        aligned = d_xy < cfg.stack_xy_tol
        # Lift needed to clear the target's top (block bottom 2 cm above it).
        need = np.maximum(t[:, 2] + 0.02 - self.half, 1e-3)
        carried = grasped | st["on_active"]

        reach = r.reach_weight * np.where(grasped | done, 1.0, 1.0 - np.tanh(r.reach_scale * d_tcp))
        grasp = r.grasp_weight * (grasped | done)
        lift_frac = np.where(aligned, 1.0, np.clip((a[:, 2] - self.half) / need, 0.0, 1.0))
        lift = r.lift_weight * np.where(done, 1.0, carried * lift_frac)
        carry_frac = np.where(aligned, 1.0, 1.0 - np.tanh(r.carry_scale * d_hover))
        carry = r.carry_weight * np.where(done, 1.0, carried * carry_frac)
        place = r.place_weight * np.where(done, 1.0, carried * aligned * (1.0 - np.tanh(r.place_scale * d_target)))
        stack = r.stack_weight * (st["num_stacked"] - 1)
        speed = self.block_speed()
        still_all = np.where(st["num_stacked"] == 3, speed.max(axis=1), np.where(st["num_stacked"] == 2, speed[:, :2].max(axis=1), speed[:, 0]))
        still = still_all < cfg.still_speed
        all_released = st["released"].all(axis=1)
        complete = done & all_released & still
        bonus = r.done_weight * complete
        penalty = r.action_penalty * np.einsum("ni,ni->n", self.ctl.last_action, self.ctl.last_action)
        reward = reach + grasp + lift + carry + place + stack + bonus - penalty

        green_lifted = st["grasped"][:, GREEN] & (st["pos"][:, GREEN, 2] - self.half > cfg.lift_height)
        stacked2 = (st["num_stacked"] >= 2) & all_released & still
        goal = np.select([self.levels == 0, self.levels == 1], [green_lifted, stacked2], complete)
        self.hold_count = np.where(goal, self.hold_count + 1, 0)
        self.success |= self.hold_count >= cfg.success_hold_steps
        lifted = grasped & (a[:, 2] - self.half > cfg.lift_height)
        info = {
            "is_success": self.success.copy(),
            "num_stacked": st["num_stacked"],
            "is_grasped": grasped,
            "is_lifted": lifted,
            "is_stacked2": st["num_stacked"] >= 2,
            "is_stacked3": st["num_stacked"] == 3,
            "is_released": all_released,
            "active_block": st["active"],
            "reward_reach": reach,
            "reward_grasp": grasp,
            "reward_lift": lift,
            "reward_carry": carry,
            "reward_place": place,
            "reward_stack": stack,
            "reward_done": bonus,
            "tcp_to_object": d_tcp,
            "object_to_target": d_target,
        }
        return reward, info

    def terminated(self) -> np.ndarray:
        """A block knocked off the table: the episode cannot succeed any more."""
        pos = self.block_pos()
        off = (pos[:, :, 2] < -0.05) | (np.abs(pos[:, :, 1]) > 0.75) | (pos[:, :, 0] < -0.35) | (pos[:, :, 0] > 1.05)
        out = off.any(axis=1)
        if self.cfg.terminate_on_success:
            out = out | self.success
        return out
