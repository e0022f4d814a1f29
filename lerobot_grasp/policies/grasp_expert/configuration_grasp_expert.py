"""``--policy.type=grasp_expert``: the scripted GraspCube expert as a LeRobot policy (no weights)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig

from lerobot_grasp.policies.common import ScriptedExpertConfigMixin, SingleStepPolicyConfig, identity_normalization
from lerobot_grasp.policies.experts.grasp_cube_expert import GraspExpertParams

_DEFAULTS = GraspExpertParams()


@PreTrainedConfig.register_subclass("grasp_expert")
@dataclass
class GraspExpertConfig(ScriptedExpertConfigMixin, SingleStepPolicyConfig, PreTrainedConfig):
    """Waypoints and tolerances of the scripted expert (see ``GraspExpertParams``)."""

    ACTION_MODE = "joint_pos"
    TASK_CLS_PATH = "lerobot_grasp.envs.tasks.grasp_cube:GraspCubeTask"
    ENV_TYPE = "grasp_cube"

    pregrasp_height: float = _DEFAULTS.pregrasp_height
    grasp_depth: float = _DEFAULTS.grasp_depth
    lift_height: float = _DEFAULTS.lift_height
    max_tcp_step: float = _DEFAULTS.max_tcp_step
    reach_tol: float = _DEFAULTS.reach_tol
    yaw_tol: float = _DEFAULTS.yaw_tol
    close_steps: int = _DEFAULTS.close_steps
    settle_steps: int = _DEFAULTS.settle_steps
    regrasp_height: float = _DEFAULTS.regrasp_height
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=identity_normalization)
    push_to_hub: bool = False
