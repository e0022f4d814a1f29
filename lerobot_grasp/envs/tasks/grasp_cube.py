"""GraspCube: grasp a 5 cm cube and lift it (approach -> grasp -> lift -> hold).

The specification's task (``shared/seed``), re-implemented batch-first for MuJoCo.  Everything a
user may tune is in :class:`GraspCubeConfig`; the task functions take and return ``(N, ...)``
arrays.

Frames and units: world frame = robot base frame (base at the origin, x forward, z up), the table
top at z = 0, metres, radians, newtons.

Success (``info["is_success"]``), precisely: the cube is *held* -- both finger pads press on it with
at least ``grasp_threshold * grasp_force_scale`` newtons each (``is_grasped``) while its centre is
at least ``hold_height`` above the table -- for ``success_hold_steps`` consecutive control steps.
Once reached it stays true until the episode ends (it is latched, so "any step" and "last step"
agree).  ``is_lifted``: grasped with the centre at least ``lift_height`` above the table.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lerobot_grasp.envs import rng
from lerobot_grasp.envs.engine import BatchedSim
from lerobot_grasp.envs.names import Layout
from lerobot_grasp.envs.robot import PandaController, quat_canonical, yaw_quat
from lerobot_grasp.envs.scene import FINGER_RANGE, HOME_QPOS, ObjectSpec, SceneSpec
from lerobot_grasp.envs.tasks.base import Task, TaskConfig, squeeze_forces

TASK_DESCRIPTION = "Grasp the red cube and lift it."

# ----------------------------------------------------------------------------- configuration


@dataclass
class CurriculumLevel:
    """One curriculum level (the spec's ``GraspCurriculum.get_task_params``)."""

    pos_range: float  # cube xy offset from the nominal position, uniform in [-r, r] per axis [m]
    rot_range: float  # cube yaw, uniform in [-r, r] [rad]
    num_distractors: int = 0
    #: > 0: positions outside the inner square [-min, min]^2 only (generalisation tests).
    pos_range_min: float = 0.0


def default_levels() -> list[CurriculumLevel]:
    return [
        CurriculumLevel(pos_range=0.02, rot_range=0.0),
        CurriculumLevel(pos_range=0.10, rot_range=0.0),
        CurriculumLevel(pos_range=0.15, rot_range=3.14),
        CurriculumLevel(pos_range=0.20, rot_range=3.14, num_distractors=5),
    ]


@dataclass
class DomainRandomization:
    """Per-episode cube parameters: edge length [m], mass and friction scales (uniform)."""

    cube_size: tuple[float, float] = (0.05, 0.05)
    mass_scale: tuple[float, float] = (1.0, 1.0)
    friction_scale: tuple[float, float] = (1.0, 1.0)

    def is_identity(self, base_size: float) -> bool:
        return (
            self.cube_size == (base_size, base_size)
            and self.mass_scale == (1.0, 1.0)
            and self.friction_scale == (1.0, 1.0)
        )


#: Ranges used for training with ``randomization="train"``.
TRAIN_RANDOMIZATION = DomainRandomization((0.045, 0.055), (0.75, 1.5), (0.75, 1.25))
#: Held out for generalisation tests only (covers values never seen in training).
HELDOUT_RANDOMIZATION = DomainRandomization((0.04, 0.06), (0.5, 2.0), (0.5, 1.5))
RANDOMIZATION_PRESETS = {
    "none": DomainRandomization(),
    "train": TRAIN_RANDOMIZATION,
    "heldout": HELDOUT_RANDOMIZATION,
}


@dataclass
class GraspRewardConfig:
    """Weights and thresholds of the spec's four reward phases."""

    approach_weight: float = 1.0
    approach_scale: float = 5.0  # 1 - tanh(scale * d)
    near_threshold: float = 0.05  # m, TCP-cube distance that enables the grasp term
    grasp_weight: float = 1.0
    grasp_force_scale: float = 10.0  # N; measured pad force / scale = the spec's gripper_force
    grasp_threshold: float = 0.1  # normalised force on *each* pad that counts as grasped
    lift_weight: float = 20.0  # spec: 1.0 (its lift term then tops out at 0.3, no pull to lift)
    lift_start: float = 0.005  # m above the cube's resting height (spec: object height 0.1)
    lift_max: float = 0.3  # m, clamp of the lift term
    hold_weight: float = 5.0
    hold_height: float = 0.2  # m above the table
    #: Cost per unit of Cartesian command pushed into the workspace walls (``PandaController.
    #: wall_push``; Cartesian action modes only).  Without it "down" is free once the hand is at
    #: the table, the policy's mean settles on pushing down while it grasps, and lifting has to be
    #: found by a run of rare upward samples (the seed-7 no-lift plateau, docs/PPO.md).
    wall_weight: float = 0.5


@dataclass
class GraspCubeConfig(TaskConfig):
    """GraspCube's options (timing, action mode and level: :class:`TaskConfig`)."""

    cube_size: float = 0.05  # edge length [m]
    cube_mass: float = 0.1  # kg
    cube_friction: float = 1.0
    cube_nominal_xy: tuple[float, float] = (0.5, 0.0)
    levels: list[CurriculumLevel] = field(default_factory=default_levels)
    randomization: str = "none"  # none | train | heldout
    #: Explicit ranges, overriding the ``randomization`` preset (generalisation suites).
    custom_randomization: DomainRandomization | None = None
    reward: GraspRewardConfig = field(default_factory=GraspRewardConfig)
    lift_height: float = 0.1  # m, for is_lifted
    success_hold_steps: int = 10
    terminate_on_success: bool = False
    distractor_min_dist: float = 0.1  # m between the cube and any distractor centre
    max_distractors: int = 5

    def validate(self) -> None:
        super().validate()
        if self.randomization not in RANDOMIZATION_PRESETS:
            raise ValueError(
                f"randomization must be one of {sorted(RANDOMIZATION_PRESETS)}, got {self.randomization!r}"
            )
        if not 0.02 <= self.cube_size <= 0.07:
            raise ValueError(f"cube_size must be in [0.02, 0.07] m (gripper stroke 0.08 m), got {self.cube_size}")
        if self.cube_mass <= 0:
            raise ValueError(f"cube_mass must be positive, got {self.cube_mass}")
        for lvl in self.levels:
            if not 0 <= lvl.num_distractors <= self.max_distractors:
                raise ValueError(f"num_distractors must be in [0, {self.max_distractors}], got {lvl.num_distractors}")
            if lvl.pos_range < 0 or lvl.rot_range < 0:
                raise ValueError("pos_range and rot_range must be >= 0")


#: ``environment_state`` of GraspCube (:func:`object_observation`).
ENV_LAYOUT = Layout(
    ("cube.pos", ["cube.x", "cube.y", "cube.z"]),
    ("cube.quat", ["cube.qw", "cube.qx", "cube.qy", "cube.qz"]),
    ("cube_minus_tcp", [f"cube_minus_tcp.{a}" for a in "xyz"]),
)


def object_observation(pos: np.ndarray, quat: np.ndarray, tcp: np.ndarray) -> np.ndarray:
    """``environment_state`` (:data:`ENV_LAYOUT`) from the cube pose (base frame, quat w x y z) and the TCP position.

    Shared with the real-robot adapter (``lerobot_grasp.deploy.adapter``).
    """
    return ENV_LAYOUT.join(pos, quat_canonical(quat), pos - tcp)


# ----------------------------------------------------------------------------- the task

_DISTRACTOR_SHAPES = [
    ("box", (0.02, 0.02, 0.02), (0.15, 0.45, 0.85, 1.0)),
    ("cylinder", (0.02, 0.025), (0.95, 0.8, 0.1, 1.0)),
    ("box", (0.015, 0.03, 0.02), (0.2, 0.7, 0.3, 1.0)),
    ("cylinder", (0.025, 0.02), (0.6, 0.3, 0.8, 1.0)),
    ("box", (0.025, 0.015, 0.015), (0.9, 0.5, 0.2, 1.0)),
]


class GraspCubeTask(Task):
    """Reset distribution, object observation, reward and success of GraspCube, batch-first."""

    description = TASK_DESCRIPTION
    #: ``environment_state`` (what :meth:`observe` writes): cube position, quaternion, cube - TCP.
    #: Its names are those of the datasets, the LeRobot descriptor and the ROS 2 adapter.
    env_layout = ENV_LAYOUT
    env_state_names = ENV_LAYOUT.names
    env_state_dim = ENV_LAYOUT.dim
    #: ``lerobot-grasp-eval`` / LeRobot ``info["metrics"]``: name -> info key ("happened in the episode").
    eval_metrics = {"success": "is_success", "grasp": "is_grasped", "lift": "is_lifted", "hold": "is_held"}
    #: Task arrays that ``ManipulationVectorEnv.state_dict`` saves for exact resume.
    stateful = ("hold_count", "success", "cube_half")

    def __init__(self, cfg: GraspCubeConfig) -> None:
        super().__init__(cfg)
        self.dr = cfg.custom_randomization or RANDOMIZATION_PRESETS[cfg.randomization]
        #: Curriculum parameters as arrays indexed by level (vectorised resets).
        self.level_table = {
            k: np.array([getattr(lv, k) for lv in cfg.levels])
            for k in ("pos_range", "rot_range", "num_distractors", "pos_range_min")
        }
        half = cfg.cube_size / 2
        objects = [
            ObjectSpec(
                "cube",
                size=(half, half, half),
                mass=cfg.cube_mass,
                rgba=(0.85, 0.15, 0.12, 1.0),
                friction=(cfg.cube_friction, 0.01, 0.001),
                park_pos=(*cfg.cube_nominal_xy, half),
            )
        ]
        for k in range(cfg.max_distractors):
            shape, size, rgba = _DISTRACTOR_SHAPES[k % len(_DISTRACTOR_SHAPES)]
            objects.append(
                ObjectSpec(
                    f"distractor{k}",
                    shape=shape,
                    size=size,
                    mass=0.05,
                    rgba=rgba,
                    park_pos=self._park_pos(k),
                    sense_contacts=False,
                )
            )
        self.scene = SceneSpec(objects=objects, timestep=cfg.physics_dt)

    @classmethod
    def eval_shifts(cls) -> list[dict]:
        """Shifts the policy never saw in training (DR ranges are HELDOUT's, outside TRAIN's)."""
        wide = default_levels() + [CurriculumLevel(pos_range=0.25, rot_range=3.14, num_distractors=0, pos_range_min=0.2)]

        def dr(size=(0.05, 0.05), mass=(1.0, 1.0), friction=(1.0, 1.0)) -> dict:
            return {"custom_randomization": DomainRandomization(size, mass, friction)}

        return [
            dict(name="positions_outside", level=4, levels=wide,
                 description="cube 0.20-0.25 m from the nominal position on one axis (training: <= 0.20)"),
            dict(name="cube_size_4-6cm", level=2, overrides=dr(size=(0.04, 0.06)),
                 description="cube edge 4-6 cm (training: 5 cm)"),
            dict(name="mass_x0.5-2", level=2, overrides=dr(mass=(0.5, 2.0)), description="cube mass x0.5-x2"),
            dict(name="friction_x0.5-1.5", level=2, overrides=dr(friction=(0.5, 1.5)),
                 description="cube friction x0.5-x1.5"),
            dict(name="distractors_all_shifts", level=3, overrides=dr((0.04, 0.06), (0.5, 2.0), (0.5, 1.5)),
                 description="level 3 clutter with every held-out shift at once"),
        ]

    @staticmethod
    def _park_pos(k: int) -> tuple[float, float, float]:
        # Parked objects float (gravity compensated, no collisions) under the table.
        return (-0.2 + 0.1 * k, 0.9, -0.3)

    # ------------------------------------------------------------------ binding to a sim
    def bind(self, sim: BatchedSim, controller: PandaController) -> None:
        super().bind(sim, controller)
        m = sim.model
        self.cube_qadr = m.jnt_qposadr[m.joint("cube_joint").id]
        self.cube_dadr = m.jnt_dofadr[m.joint("cube_joint").id]
        self.cube_geom = m.geom("cube").id
        self.cube_body = m.body("cube").id
        self.distractor_qadr = np.array(
            [m.jnt_qposadr[m.joint(f"distractor{k}_joint").id] for k in range(self.cfg.max_distractors)]
        )
        self.distractor_dadr = np.array(
            [m.jnt_dofadr[m.joint(f"distractor{k}_joint").id] for k in range(self.cfg.max_distractors)]
        )
        self.distractor_geoms = np.array([m.geom(f"distractor{k}").id for k in range(self.cfg.max_distractors)], dtype=np.int64)
        self.distractor_bodies = np.array([m.body(f"distractor{k}").id for k in range(self.cfg.max_distractors)], dtype=np.int64)
        self.distractor_half_heights = np.array(
            [(m.geom_size[g][1] if m.geom_type[g] == 5 else m.geom_size[g][2]) for g in self.distractor_geoms]
        )
        sensor_adr = {m.sensor(i).name: m.sensor_adr[i] for i in range(m.nsensor)}
        pad_adr = [sensor_adr["left_pad_cube"], sensor_adr["right_pad_cube"]]
        self.pad_force_idx = np.concatenate([np.arange(a, a + 3) for a in pad_adr])
        self.base_cube_mass = float(m.body_mass[self.cube_body])
        self.base_cube_friction = float(m.geom_friction[self.cube_geom][0])
        self.cube_half = np.full(sim.num_envs, self.cfg.cube_size / 2)
        # Per-env model fields: the distractors of every env start parked (no collisions, floating).
        self.contype = sim.expand("geom_contype")
        self.conaffinity = sim.expand("geom_conaffinity")
        self.gravcomp = sim.expand("body_gravcomp")
        self._base_contype = int(m.geom_contype[self.cube_geom])
        self._base_conaff = int(m.geom_conaffinity[self.cube_geom])
        self.contype[:, self.distractor_geoms] = 0
        self.conaffinity[:, self.distractor_geoms] = 0
        self.gravcomp[:, self.distractor_bodies] = 1.0
        self.randomize = not self.dr.is_identity(self.cfg.cube_size)
        if self.randomize:
            self.geom_size = sim.expand("geom_size")
            self.geom_rbound = sim.expand("geom_rbound")
            self.geom_aabb = sim.expand("geom_aabb")
            self.body_mass = sim.expand("body_mass")
            self.body_inertia = sim.expand("body_inertia")
            self.geom_friction = sim.expand("geom_friction")
        n = sim.num_envs
        self.hold_count = np.zeros(n, dtype=np.int64)
        self.success = np.zeros(n, dtype=bool)

    # ------------------------------------------------------------------ reset
    def reset(self, ids: np.ndarray, keys: np.ndarray, episodes: np.ndarray, levels: np.ndarray) -> None:
        """Sample the episode of envs ``ids`` (robot, cube, distractors, randomisation)."""
        cfg, sim = self.cfg, self.sim
        n = len(ids)
        pos_range = self.level_table["pos_range"][levels]
        rot_range = self.level_table["rot_range"][levels]
        n_distr = self.level_table["num_distractors"][levels]

        # Cube parameters.
        if self.randomize:
            u = rng.uniform(keys, episodes, stream=1, num=3)
            size = self.dr.cube_size[0] + (self.dr.cube_size[1] - self.dr.cube_size[0]) * u[:, 0]
            mass = self.base_cube_mass * (self.dr.mass_scale[0] + (self.dr.mass_scale[1] - self.dr.mass_scale[0]) * u[:, 1])
            fric = self.base_cube_friction * (
                self.dr.friction_scale[0] + (self.dr.friction_scale[1] - self.dr.friction_scale[0]) * u[:, 2]
            )
            half = size / 2
            g, b = self.cube_geom, self.cube_body
            self.geom_size[ids, g] = half[:, None]
            self.geom_rbound[ids, g] = half * np.sqrt(3.0)
            self.geom_aabb[ids, g, 3:] = half[:, None]
            self.body_mass[ids, b] = mass
            self.body_inertia[ids, b] = (mass * (size**2) / 6.0)[:, None]
            self.geom_friction[ids, g, 0] = fric
            self.cube_half[ids] = half
            sim.set_const(ids)
        half = self.cube_half[ids]

        # Cube pose.
        u = rng.uniform(keys, episodes, stream=2, num=5)
        offset = (2 * u[:, :2] - 1) * pos_range[:, None]
        pos_min = self.level_table["pos_range_min"][levels]
        if np.any(pos_min > 0):  # push one axis (chosen at random) outside the inner square
            axis = (u[:, 3] < 0.5).astype(np.int64)
            sign = np.where(u[:, 4] < 0.5, -1.0, 1.0)
            mag = pos_min + (pos_range - pos_min) * np.abs(2 * u[np.arange(n), axis] - 1)
            outer = offset.copy()
            outer[np.arange(n), axis] = sign * mag
            offset = np.where((pos_min > 0)[:, None], outer, offset)
        xy = np.asarray(cfg.cube_nominal_xy) + offset
        yaw = (2 * u[:, 2] - 1) * rot_range
        sim.qpos[ids, self.cube_qadr : self.cube_qadr + 3] = np.column_stack([xy, half])
        sim.qpos[ids, self.cube_qadr + 3 : self.cube_qadr + 7] = yaw_quat(yaw)
        sim.qvel[ids, self.cube_dadr : self.cube_dadr + 6] = 0.0

        # Distractors: active ones on the table away from the cube, the rest parked.
        self._place_distractors(ids, keys, episodes, xy, n_distr, pos_range)

        # Robot at home, gripper open.
        self.ctl.reset(ids, np.tile(HOME_QPOS, (n, 1)), np.full(n, FINGER_RANGE[1]))
        self.hold_count[ids] = 0
        self.success[ids] = False

    def _place_distractors(self, ids, keys, episodes, cube_xy, n_distr, pos_range) -> None:
        cfg, sim = self.cfg, self.sim
        n, kmax, cand = len(ids), cfg.max_distractors, 16
        u = rng.uniform(keys, episodes, stream=3, num=kmax * cand * 3).reshape(n, kmax, cand, 3)
        region = np.maximum(pos_range, 0.1)[:, None, None, None]
        cand_xy = np.asarray(cfg.cube_nominal_xy) + (2 * u[..., :2] - 1) * region
        placed = np.zeros((n, kmax, 2))
        for k in range(kmax):  # over distractor slots (5), vectorised over envs and candidates
            ok = np.linalg.norm(cand_xy[:, k] - cube_xy[:, None], axis=-1) >= cfg.distractor_min_dist
            for j in range(k):
                ok &= np.linalg.norm(cand_xy[:, k] - placed[:, j, None], axis=-1) >= 0.07
            first = np.where(ok.any(axis=1), ok.argmax(axis=1), -1)
            chosen = cand_xy[np.arange(n), k, np.maximum(first, 0)]
            active = (k < n_distr) & (first >= 0)
            placed[:, k] = np.where(active[:, None], chosen, np.nan)
            qa = self.distractor_qadr[k]
            park = np.asarray(self._park_pos(k))
            z = self.distractor_half_heights[k]
            pos = np.where(active[:, None], np.column_stack([chosen, np.full(n, z)]), park)
            sim.qpos[ids, qa : qa + 3] = pos
            sim.qpos[ids, qa + 3 : qa + 7] = yaw_quat(2 * np.pi * u[:, k, 0, 2])
            sim.qvel[ids, self.distractor_dadr[k] : self.distractor_dadr[k] + 6] = 0.0
            g, b = self.distractor_geoms[k], self.distractor_bodies[k]
            self.contype[ids, g] = np.where(active, self._base_contype, 0)
            self.conaffinity[ids, g] = np.where(active, self._base_conaff, 0)
            self.gravcomp[ids, b] = np.where(active, 0.0, 1.0)

    # ------------------------------------------------------------------ observation
    def cube_pos(self) -> np.ndarray:
        return self.sim.qpos[:, self.cube_qadr : self.cube_qadr + 3]

    def observe(self) -> np.ndarray:
        """``environment_state``: cube position, orientation (w >= 0) and position - TCP."""
        return object_observation(
            self.cube_pos(), self.sim.qpos[:, self.cube_qadr + 3 : self.cube_qadr + 7], self.ctl.tcp_pos()
        )

    # ------------------------------------------------------------------ reward and success
    def pad_forces(self) -> np.ndarray:
        """(N, 2) squeezing force [N] of the left and right pad on the cube.

        From MuJoCo ``contact`` sensors (net force of all pad-cube contacts, world frame, during
        the last physics substep), projected on each finger's closing direction (the hand's y
        axis): pads pressing down on the top of the cube, or brushing its side, do not count as
        a grasp -- only the two pads squeezing it from opposite sides do (force within 45 degrees
        of the closing direction).
        """
        f = self.sim.sensordata[:, self.pad_force_idx].reshape(-1, 2, 3)
        return squeeze_forces(f, self.ctl.tcp_mat()[:, :, 1])[0]

    def evaluate(self) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Reward and info arrays for the current state (advances the hold counter)."""
        r = self.cfg.reward
        tcp = self.ctl.tcp_pos()
        cube = self.cube_pos()
        diff = tcp - cube
        dist = np.sqrt(np.einsum("ni,ni->n", diff, diff))
        height = cube[:, 2]

        approach = r.approach_weight * (1.0 - np.tanh(r.approach_scale * dist))
        is_near = dist < r.near_threshold
        grasp_force = self.pad_forces().min(axis=1) / r.grasp_force_scale
        grasp = r.grasp_weight * is_near * np.clip(grasp_force, 0.0, 1.0)
        is_grasped = grasp_force > r.grasp_threshold
        lift = r.lift_weight * is_grasped * np.clip(height - self.cube_half - r.lift_start, 0.0, r.lift_max)
        is_held = is_grasped & (height > r.hold_height)
        hold = r.hold_weight * is_held
        wall = r.wall_weight * self.ctl.wall_push
        reward = approach + grasp + lift + hold - wall

        self.hold_count = np.where(is_held, self.hold_count + 1, 0)
        self.success |= self.hold_count >= self.cfg.success_hold_steps
        info = {
            "is_success": self.success.copy(),
            "is_grasped": is_grasped,
            "is_lifted": is_grasped & (height > self.cfg.lift_height),
            "is_held": is_held,
            "reward_approach": approach,
            "reward_grasp": grasp,
            "reward_lift": lift,
            "reward_hold": hold,
            "reward_wall": -wall,
            "grasp_force": grasp_force,
            "object_height": height.copy(),
            "tcp_to_object": dist,
        }
        return reward, info

    def terminated(self) -> np.ndarray:
        """Cube knocked off the table (or fell through): the episode cannot succeed any more."""
        cube = self.cube_pos()
        off = (cube[:, 2] < -0.05) | (np.abs(cube[:, 1]) > 0.75) | (cube[:, 0] < -0.35) | (cube[:, 0] > 1.05)
        if self.cfg.terminate_on_success:
            off = off | self.success
        return off
