"""``--policy.type=stack_expert``: the scripted StackBlocks expert as a LeRobot policy (no weights)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_grasp.policies.common import ScriptedExpertConfigMixin, SingleStepPolicyConfig, identity_normalization
from lerobot_grasp.policies.experts.stack_blocks_expert import StackExpertParams

_DEFAULTS = StackExpertParams()


@PreTrainedConfig.register_subclass("stack_expert")
@dataclass
class StackExpertConfig(ScriptedExpertConfigMixin, SingleStepPolicyConfig, PreTrainedConfig):
    """Heights and tolerances of the scripted expert (see ``StackExpertParams``)."""

    ACTION_MODE = "ee_delta_pos_yaw"
    TASK_CLS_PATH = "lerobot_grasp.envs.tasks.stack_blocks:StackBlocksTask"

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

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=1e-4)

    def get_scheduler_preset(self):
        return None

    def validate_features(self) -> None:
        from lerobot_grasp.envs.tasks.stack_blocks import StackBlocksTask

        missing = [k for k in (OBS_STATE, OBS_ENV_STATE) if k not in self.input_features]
        if missing:
            raise ValueError(
                f"stack_expert needs input features {missing}; use --env.type=stack_blocks"
            )
        env_dim = self.input_features[OBS_ENV_STATE].shape
        if env_dim != (StackBlocksTask.env_state_dim,):
            raise ValueError(
                f"stack_expert reads StackBlocks observations ({StackBlocksTask.env_state_dim}-D "
                f"environment_state), got {env_dim}; use --env.type=stack_blocks"
            )
        if self.action_feature is None or self.action_feature.shape != (5,):
            shape = None if self.action_feature is None else self.action_feature.shape
            raise ValueError(
                f"stack_expert emits 5-D ee_delta_pos_yaw actions; the env's action feature is {shape} "
                "(use --env.action_mode=ee_delta_pos_yaw, the stack_blocks default)"
            )
