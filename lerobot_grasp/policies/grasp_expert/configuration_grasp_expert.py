"""``--policy.type=grasp_expert``: the scripted GraspCube expert as a LeRobot policy (no weights)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig

from lerobot_grasp.policies.common import ScriptedExpertConfigMixin, SingleStepPolicyConfig, identity_normalization
from lerobot_grasp.policies.experts.grasp_cube_expert import GraspExpertParams
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

_DEFAULTS = GraspExpertParams()


@PreTrainedConfig.register_subclass("grasp_expert")
@dataclass
class GraspExpertConfig(ScriptedExpertConfigMixin, SingleStepPolicyConfig, PreTrainedConfig):
    """Waypoints and tolerances of the scripted expert (see ``GraspExpertParams``)."""

    ACTION_MODE = "joint_pos"
    TASK_CLS_PATH = "lerobot_grasp.envs.tasks.grasp_cube:GraspCubeTask"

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

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=1e-4)

    def get_scheduler_preset(self):
        return None

    def validate_features(self) -> None:
        missing = [k for k in (OBS_STATE, OBS_ENV_STATE) if k not in self.input_features]
        if missing:
            raise ValueError(
                f"grasp_expert needs input features {missing}; use an env that provides "
                "'agent_pos' and 'environment_state' (e.g. --env.type=grasp_cube)"
            )
        if self.action_feature is None or self.action_feature.shape != (8,):
            shape = None if self.action_feature is None else self.action_feature.shape
            raise ValueError(
                f"grasp_expert emits 8-D joint_pos actions; the env's action feature is {shape} "
                "(use --env.action_mode=joint_pos)"
            )
