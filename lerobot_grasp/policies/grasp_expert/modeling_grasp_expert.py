"""The scripted GraspCube expert behind LeRobot's policy interface."""

from __future__ import annotations

from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_grasp.policies.experts.grasp_cube_expert import GraspCubeExpert, GraspExpertParams
from lerobot_grasp.policies.experts.policy import ScriptedExpertMixin
from lerobot_grasp.policies.grasp_expert.configuration_grasp_expert import GraspExpertConfig


class GraspExpertPolicy(ScriptedExpertMixin, PreTrainedPolicy):
    config_class = GraspExpertConfig
    name = "grasp_expert"

    def __init__(self, config: GraspExpertConfig, **kwargs) -> None:
        super().__init__(config)
        config.validate_features()
        params = GraspExpertParams(**{k: getattr(config, k) for k in GraspExpertParams.__dataclass_fields__})
        self._init_expert(GraspCubeExpert(params))
