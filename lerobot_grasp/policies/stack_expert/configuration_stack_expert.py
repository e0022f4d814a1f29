"""``--policy.type=stack_expert``: the scripted StackBlocks expert as a LeRobot policy (no weights)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig

from lerobot_grasp.policies.common import ScriptedExpertConfigMixin, SingleStepPolicyConfig, identity_normalization
from lerobot_grasp.policies.experts.stack_blocks_expert import StackExpertParams

_DEFAULTS = StackExpertParams()


@PreTrainedConfig.register_subclass("stack_expert")
@dataclass
class StackExpertConfig(ScriptedExpertConfigMixin, SingleStepPolicyConfig, PreTrainedConfig):
    """Heights and tolerances of the scripted expert (see ``StackExpertParams``)."""

    ACTION_MODE = "ee_delta_pos_yaw"
    TASK_CLS_PATH = "lerobot_grasp.envs.tasks.stack_blocks:StackBlocksTask"
    ENV_TYPE = "stack_blocks"

    approach_height: float = _DEFAULTS.approach_height
    safe_height: float = _DEFAULTS.safe_height
    hover_clearance: float = _DEFAULTS.hover_clearance
    travel_clearance: float = _DEFAULTS.travel_clearance
    release_height: float = _DEFAULTS.release_height
    align_tol: float = _DEFAULTS.align_tol
    reach_tol: float = _DEFAULTS.reach_tol
    grasp_tol: float = _DEFAULTS.grasp_tol
    yaw_tol: float = _DEFAULTS.yaw_tol
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=identity_normalization)
    push_to_hub: bool = False
