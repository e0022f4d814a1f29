"""LeRobot ``EnvConfig`` types: ``--env.type=grasp_cube`` / ``stack_blocks`` (thin glue over the gym envs)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lerobot_grasp.envs.robot import ACTION_MODES, action_dim, robot_state_dim
from lerobot_grasp.envs.tasks.base import check_level
from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask
from lerobot_grasp.envs.tasks.stack_blocks import StackBlocksConfig, StackBlocksTask
from lerobot_grasp.envs.vector_env import CAMERAS, OBS_TYPES, PIXEL_OBS_TYPES

class EnvConfigError(Exception):
    """An invalid ``--env.*`` option (not a ValueError: draccus reports other errors in one line)."""


VECTORIZATIONS = ("batched", "gym")
STATE_LAYOUTS = ("split", "joined")


@dataclass
class ManipulationEnvConfig(EnvConfig):
    """Fields shared by every lerobot_grasp task (LeRobot 0.7 simulator: see :mod:`lerobot_grasp.envs.sim`).

    ``action_mode``, ``obs_type`` and ``image_size`` left unset are taken from the policy of the
    command line (``--policy.path``: its ``train_config.json`` or its features), else the task's
    defaults; set to something the policy was not trained on, the config refuses in one line.
    """

    #: Control steps per episode (at ``fps``).
    episode_length: int = 125
    #: Curriculum level every env starts at (0 = easiest).
    curriculum_level: int = 0
    #: ``state`` (joints + object pose) | ``pixels_state`` (adds front + wrist cameras) | ``pixels``
    #: (front + wrist cameras + proprioception only: what a real arm has); unset: the policy's.
    obs_type: str | None = None
    #: joint_pos | joint_vel | ee_delta | ee_delta_pos | ee_delta_pos_yaw; unset: the policy's, else the task's.
    action_mode: str | None = None
    #: Domain-randomisation preset: none | train | heldout (grasp_cube; the others have none).
    randomization: str = "none"
    #: Visual randomisation (lights, colours, cameras, pixel noise; camera observations only):
    #: none | train | heldout (disjoint from train) -- :mod:`lerobot_grasp.envs.visual`.
    visual_randomization: str = "none"
    #: Camera image side for ``obs_type=pixels_state`` / ``pixels`` [px]; unset: the policy's, else 128.
    image_size: int | None = None
    #: Size of frames from ``render()`` (our own tools' videos) [px].
    render_height: int = 480
    render_width: int = 640
    #: ``obs_type=state``: a front-camera preview (``observation.images.front``, this side in px) for
    #: the first ``preview_envs`` envs of a batch, black for the rest: LeRobot's videos need one.
    preview_envs: int = 10
    preview_size: int = 96
    #: ``batched``: one VectorEnv stepping every env in MuJoCo's C threads (default);
    #: ``gym``: LeRobot's per-env path (one gymnasium env per batch entry).
    vectorization: str = "batched"
    #: MuJoCo threads of the batched engine (None: one per core).
    num_threads: int | None = None
    #: ``split``: ``observation.state`` + ``observation.environment_state``; ``joined``: the object
    #: state appended to ``observation.state`` (a LeRobot Robot has one state vector). Unset: joined
    #: as ``--robot.type=sim``'s env or for a policy trained on joined states, else split.
    state_layout: str | None = None
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    features_map: dict[str, str] = field(default_factory=dict)

    #: Set by each task.
    NUM_LEVELS: ClassVar[int] = 1
    TASK_CLS: ClassVar[type | None] = None
    DEFAULT_ACTION_MODE: ClassVar[str] = "joint_pos"

    def __post_init__(self) -> None:
        try:
            self._validate()
        except ValueError as exc:  # draccus prints this one as a one-line "error:", not a traceback
            raise EnvConfigError(f"--env.type={self.type}: {exc}") from None

    def _validate(self) -> None:
        from lerobot_grasp.envs.policy_contract import resolve_from_policy

        if self.randomization != "none" and "randomization" not in self._task_fields():
            raise ValueError(
                f"env.randomization={self.randomization!r}: {self.type} has no domain-randomisation presets; "
                "leave it at 'none'"
            )
        resolve_from_policy(self)
        check_level(self.curriculum_level, self.NUM_LEVELS)
        if self.episode_length < 1:
            raise ValueError(f"env.episode_length must be >= 1 control steps, got {self.episode_length}")
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"env.obs_type must be one of {OBS_TYPES}, got {self.obs_type!r}")
        from lerobot_grasp.envs.visual import VISUAL_PRESETS

        if self.visual_randomization not in VISUAL_PRESETS:
            raise ValueError(f"env.visual_randomization must be one of {sorted(VISUAL_PRESETS)}, got {self.visual_randomization!r}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"env.action_mode must be one of {ACTION_MODES}, got {self.action_mode!r}")
        if self.vectorization not in VECTORIZATIONS:
            raise ValueError(f"env.vectorization must be one of {VECTORIZATIONS}, got {self.vectorization!r}")
        if self.image_size < 16:
            raise ValueError(f"env.image_size must be >= 16, got {self.image_size}")
        if self.preview_envs < 0 or self.preview_size < 16:
            raise ValueError("env.preview_envs must be >= 0 and env.preview_size >= 16")
        if self.state_layout not in STATE_LAYOUTS:
            raise ValueError(f"env.state_layout must be one of {STATE_LAYOUTS}, got {self.state_layout!r}")
        # The policy-side features (LeRobot keys), as the simulator's descriptor gives them.
        state_dim, env_dim = robot_state_dim(self.action_mode), self.TASK_CLS.env_state_dim
        self.features = {ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim(self.action_mode),))}
        if self.obs_type == "pixels":  # proprioception only: no object state, joined or not
            self.features[OBS_STATE] = PolicyFeature(type=FeatureType.STATE, shape=(state_dim,))
        elif self.state_layout == "joined":
            self.features[OBS_STATE] = PolicyFeature(type=FeatureType.STATE, shape=(state_dim + env_dim,))
        else:
            self.features[OBS_STATE] = PolicyFeature(type=FeatureType.STATE, shape=(state_dim,))
            self.features[OBS_ENV_STATE] = PolicyFeature(type=FeatureType.ENV, shape=(env_dim,))
        if self.obs_type in PIXEL_OBS_TYPES:
            for cam in CAMERAS:
                self.features[f"{OBS_IMAGES}.{cam}"] = PolicyFeature(
                    type=FeatureType.VISUAL, shape=(self.image_size, self.image_size, 3)
                )
        self.features_map = {key: key for key in self.features}

    @property
    def package_name(self) -> str:
        return "lerobot_grasp"

    def _task_fields(self) -> set[str]:
        """Field names of the task config behind this env config."""
        from lerobot_grasp.envs.registration import TASKS

        return {f.name for f in dataclasses.fields(TASKS[self.gym_id][1])}

    def task_kwargs(self) -> dict:
        """Task-config fields set from this env config."""
        kw = {
            "curriculum_level": self.curriculum_level,
            "action_mode": self.action_mode,
            "randomization": self.randomization,
            "control_freq": float(self.fps),
            "episode_length_s": self.episode_length / self.fps,
        }
        if "randomization" not in self._task_fields():
            kw.pop("randomization")
        return kw

    @property
    def gym_kwargs(self) -> dict:
        return {
            **self.task_kwargs(),
            "obs_type": self.obs_type,
            "image_size": (self.image_size, self.image_size),
            "visual_randomization": self.visual_randomization,
            "render_mode": "rgb_array",
            "render_size": (self.render_height, self.render_width),
            "max_episode_steps": self.episode_length,
        }

    def make_batched(self, num_envs: int, *, autoreset: bool = False, evaluation: bool = False,
                     num_threads: int | None = None, render_mode: str | None = None, **task_overrides):
        """The batched env (``ManipulationVectorEnv``) of this config: the one way every tool builds one.

        ``autoreset``: training's rolling episodes (off: rounds of episodes, as evaluation and
        recording play them). ``evaluation``: episodes start from scratch (no intermediate-stage
        starts). ``num_threads``: MuJoCo threads (None: this config's ``num_threads``, else one per
        core). ``task_overrides``: task-config fields on top of this config's (``curriculum_level``,
        ``levels``, ``physics_dt``, ...).
        """
        from lerobot_grasp.envs.registration import make_vector_env

        kwargs = {**self.gym_kwargs, "render_mode": render_mode, "autoreset": autoreset,
                  "num_threads": self.num_threads if num_threads is None else num_threads}
        if evaluation and "intermediate_starts" in kwargs:  # evaluate from scratch, never mid-task
            kwargs["intermediate_starts"] = False
        kwargs.update(task_overrides)
        return make_vector_env(self.gym_id, num_envs=num_envs, **kwargs)

    def sim_settings(self) -> dict:
        """LeRobot 0.7's simulator settings (``make_env``, ``--robot.type=sim``, ``lerobot-env-server``)."""
        from lerobot_grasp.envs import sim

        preview = (self.preview_size,) * 2 if self.preview_envs else None
        declared = sim.settings(
            self.gym_id, self.fps, self.action_mode, self.obs_type, (self.image_size,) * 2, preview, self.state_layout
        )
        kwargs = {**self.gym_kwargs, "preview_size": preview, "joined_state": self.state_layout == "joined"}
        kwargs.pop("max_episode_steps")
        if self.vectorization == "gym":
            integration = {
                "type": "gym",
                "kwargs": {"gym_id": self.gym_id, "gym_kwargs": kwargs, "disable_env_checker": True},
            }
        else:
            # Our own installed folder, not downloaded code: trusting it is trusting this package.
            make_env_kwargs = {
                "gym_id": self.gym_id, **kwargs, "preview_envs": self.preview_envs, "num_threads": self.num_threads
            }
            integration = {
                "type": "envhub",
                "kwargs": {"hub_path": sim.SIM_DIR, "trust_remote_code": True, "make_env_kwargs": make_env_kwargs},
            }
        return {**declared, **integration, "task": self.task}

    def get_env_processors(self):
        """(preprocessor, postprocessor) LeRobot runs around the policy: splits a joined state if needed."""
        from lerobot.processor import PolicyProcessorPipeline

        from lerobot_grasp.envs.processor_split_state import SplitJoinedStateStep

        steps = []
        if getattr(self, "split_state_for_policy", False):
            steps.append(SplitJoinedStateStep(state_dim=robot_state_dim(self.action_mode)))
        return PolicyProcessorPipeline(steps=steps), PolicyProcessorPipeline(steps=[])


@EnvConfig.register_subclass("grasp_cube")
@dataclass
class GraspCubeEnv(ManipulationEnvConfig):
    """Franka grasp-and-lift of a 5 cm cube (``lerobot_grasp/GraspCube-v0``)."""

    task: str | None = "GraspCube-v0"
    fps: int = int(GraspCubeConfig().control_freq)
    episode_length: int = GraspCubeConfig().max_episode_steps
    NUM_LEVELS: ClassVar[int] = len(GraspCubeConfig().levels)
    TASK_CLS: ClassVar[type] = GraspCubeTask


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
    intermediate_starts: bool = False
    #: Overrides the fraction of intermediate-stage starts of levels 1 and 2 (None: the task's
    #: defaults, 0.5 and 0.6); only used with ``intermediate_starts``.
    intermediate_fraction: float | None = None
    NUM_LEVELS: ClassVar[int] = len(StackBlocksConfig().levels)
    TASK_CLS: ClassVar[type] = StackBlocksTask
    DEFAULT_ACTION_MODE: ClassVar[str] = "ee_delta_pos_yaw"

    def _validate(self) -> None:
        if self.intermediate_fraction is not None and not 0.0 <= self.intermediate_fraction <= 1.0:
            raise ValueError(f"env.intermediate_fraction must be in [0, 1], got {self.intermediate_fraction}")
        super()._validate()

    def task_kwargs(self) -> dict:
        kw = super().task_kwargs()
        kw["intermediate_starts"] = self.intermediate_starts
        if self.intermediate_fraction is not None:
            from lerobot_grasp.envs.tasks.stack_blocks import default_stack_levels

            levels = default_stack_levels()
            for lv in levels[1:]:
                lv.intermediate_fraction = self.intermediate_fraction
            kw["levels"] = levels
        return kw
