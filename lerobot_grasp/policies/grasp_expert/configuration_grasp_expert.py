"""``--policy.type=grasp_expert``: the scripted GraspCube expert as a LeRobot policy (no weights)."""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig

from lerobot_grasp.policies.common import ScriptedExpertConfigMixin, SingleStepPolicyConfig, identity_normalization
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE


@PreTrainedConfig.register_subclass("grasp_expert")
@dataclass
class GraspExpertConfig(ScriptedExpertConfigMixin, SingleStepPolicyConfig, PreTrainedConfig):
    """Waypoints and tolerances of the scripted expert (see ``GraspExpertParams``)."""

    ACTION_MODE = "joint_pos"
    TASK_CLS_PATH = "lerobot_grasp.envs.tasks.grasp_cube:GraspCubeTask"

    pregrasp_height: float = 0.10
    grasp_depth: float = 0.0
    lift_height: float = 0.30
    max_tcp_step: float = 0.05
    reach_tol: float = 0.012
    yaw_tol: float = 0.08
    close_steps: int = 8
    settle_steps: int = 10
    regrasp_height: float = 0.035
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
