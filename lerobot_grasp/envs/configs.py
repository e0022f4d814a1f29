"""LeRobot ``EnvConfig`` types: ``--env.type=grasp_cube`` / ``stack_blocks`` (thin glue over the gym envs)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lerobot_grasp.envs.robot import ACTION_MODES, action_dim, robot_state_dim
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, check_level
from lerobot_grasp.envs.tasks.stack_blocks import StackBlocksConfig, StackBlocksTask
from lerobot_grasp.envs.vector_env import CAMERAS, OBS_TYPES

VECTORIZATIONS = ("batched", "gym")


@dataclass
class ManipulationEnvConfig(EnvConfig):
    """Fields shared by every lerobot_grasp task."""

    episode_length: int = 125  # control steps (at ``fps``)
    curriculum_level: int = 0
    obs_type: str = "state"  # state | pixels_state (adds front + wrist cameras)
    action_mode: str = "joint_pos"  # joint_pos | joint_vel | ee_delta
    randomization: str = "none"  # none | train | heldout (domain-randomisation preset)
    image_size: int = 128
    render_height: int = 480
    render_width: int = 640
    #: ``batched``: one VectorEnv stepping every env in MuJoCo's C threads (fast, default);
    #: ``gym``: LeRobot's default Sync/AsyncVectorEnv over single envs.
    vectorization: str = "batched"
    num_threads: int | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    #: Set by each task.
    ENV_STATE_DIM: ClassVar[int] = 0
    NUM_LEVELS: ClassVar[int] = 1

    def __post_init__(self) -> None:
        check_level(self.curriculum_level, self.NUM_LEVELS)
        if self.episode_length < 1:
            raise ValueError(f"env.episode_length must be >= 1 control steps, got {self.episode_length}")
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"env.obs_type must be one of {OBS_TYPES}, got {self.obs_type!r}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"env.action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        if self.vectorization not in VECTORIZATIONS:
            raise ValueError(f"env.vectorization must be one of {VECTORIZATIONS}, got {self.vectorization!r}")
        if self.image_size < 16:
            raise ValueError(f"env.image_size must be >= 16, got {self.image_size}")
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim(self.action_mode),)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(robot_state_dim(self.action_mode),)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(self.ENV_STATE_DIM,)),
        }
        self.features_map = {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
        }
        if self.obs_type == "pixels_state":
            for cam in CAMERAS:
                self.features[f"pixels/{cam}"] = PolicyFeature(
                    type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3)
                )
                self.features_map[f"pixels/{cam}"] = f"{OBS_IMAGES}.{cam}"

    @property
    def package_name(self) -> str:
        return "lerobot_grasp"

    def task_kwargs(self) -> dict:
        """Task-config fields set from this env config."""
        return {
            "curriculum_level": self.curriculum_level,
            "action_mode": self.action_mode,
            "randomization": self.randomization,
            "control_freq": float(self.fps),
            "episode_length_s": self.episode_length / self.fps,
        }

    @property
    def gym_kwargs(self) -> dict:
        return {
            **self.task_kwargs(),
            "obs_type": self.obs_type,
            "image_size": (self.image_size, self.image_size),
            "render_mode": "rgb_array",
            "render_size": (self.render_height, self.render_width),
            "max_episode_steps": self.episode_length,
        }

    def create_envs(self, n_envs: int, use_async_envs: bool = False):
        if self.vectorization == "gym":
            return super().create_envs(n_envs, use_async_envs=use_async_envs)
        import lerobot_grasp  # noqa: F401  (gym ids)

        kwargs = {**self.gym_kwargs, "num_threads": self.num_threads}
        vec = gym.make_vec(self.gym_id, num_envs=n_envs, vectorization_mode="vector_entry_point", **kwargs)
        return {self.type: {0: vec}}


@EnvConfig.register_subclass("grasp_cube")
@dataclass
class GraspCubeEnv(ManipulationEnvConfig):
    """Franka grasp-and-lift of a 5 cm cube (``lerobot_grasp/GraspCube-v0``)."""

    task: str | None = "GraspCube-v0"
    fps: int = int(GraspCubeConfig().control_freq)
    episode_length: int = GraspCubeConfig().max_episode_steps
    ENV_STATE_DIM: ClassVar[int] = 10
    NUM_LEVELS: ClassVar[int] = len(GraspCubeConfig().levels)


@EnvConfig.register_subclass("stack_blocks")
@dataclass
class StackBlocksEnv(ManipulationEnvConfig):
    """Franka stacking red, green and blue 5 cm blocks (``lerobot_grasp/StackBlocks-v0``).

    Curriculum levels: 0 lift the green block, 1 green on red, 2 blue on green on red.
    ``intermediate_starts=true`` (training) starts a fraction of episodes from intermediate
    stages (a block already stacked or in the gripper); evaluation leaves it off.
    """

    task: str | None = "StackBlocks-v0"
    fps: int = int(StackBlocksConfig().control_freq)
    episode_length: int = StackBlocksConfig().max_episode_steps
    action_mode: str = "ee_delta_pos_yaw"
    intermediate_starts: bool = False
    #: Overrides the fraction of intermediate-stage starts of levels 1 and 2 (None: the task's
    #: defaults, 0.5 and 0.6); only used with ``intermediate_starts``.
    intermediate_fraction: float | None = None
    ENV_STATE_DIM: ClassVar[int] = StackBlocksTask.env_state_dim
    NUM_LEVELS: ClassVar[int] = len(StackBlocksConfig().levels)

    def __post_init__(self) -> None:
        if self.randomization != "none":
            raise ValueError(
                f"env.randomization={self.randomization!r}: stack_blocks has no domain-randomisation presets; "
                "leave it at 'none'"
            )
        if self.intermediate_fraction is not None and not 0.0 <= self.intermediate_fraction <= 1.0:
            raise ValueError(f"env.intermediate_fraction must be in [0, 1], got {self.intermediate_fraction}")
        super().__post_init__()

    def task_kwargs(self) -> dict:
        kw = super().task_kwargs()
        kw.pop("randomization")
        kw["intermediate_starts"] = self.intermediate_starts
        if self.intermediate_fraction is not None:
            from lerobot_grasp.envs.tasks.stack_blocks import default_stack_levels

            levels = default_stack_levels()
            for lv in levels[1:]:
                lv.intermediate_fraction = self.intermediate_fraction
            kw["levels"] = levels
        return kw
