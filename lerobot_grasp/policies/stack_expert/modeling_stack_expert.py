"""The scripted StackBlocks expert behind LeRobot's policy interface."""

from __future__ import annotations

from lerobot.policies.pretrained import PreTrainedPolicy

from lerobot_grasp.policies.experts.policy import ScriptedExpertMixin
from lerobot_grasp.policies.experts.stack_blocks_expert import StackBlocksExpert, StackExpertParams
from lerobot_grasp.policies.stack_expert.configuration_stack_expert import StackExpertConfig


class StackExpertPolicy(ScriptedExpertMixin, PreTrainedPolicy):
    config_class = StackExpertConfig
    name = "stack_expert"

    def __init__(self, config: StackExpertConfig, **kwargs) -> None:
        super().__init__(config)
        config.validate_features()
        fields = set(StackExpertParams.__dataclass_fields__) & set(StackExpertConfig.__dataclass_fields__)
        self._init_expert(StackBlocksExpert(StackExpertParams(**{k: getattr(config, k) for k in fields})))
