"""The scripted StackBlocks expert behind LeRobot's policy interface."""

from __future__ import annotations

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from torch import Tensor, nn

from lerobot_grasp.policies.experts.stack_blocks_expert import StackBlocksExpert, StackExpertParams
from lerobot_grasp.policies.stack_expert.configuration_stack_expert import StackExpertConfig


class StackExpertPolicy(PreTrainedPolicy):
    config_class = StackExpertConfig
    name = "stack_expert"

    def __init__(self, config: StackExpertConfig, **kwargs) -> None:
        super().__init__(config)
        config.validate_features()
        fields = set(StackExpertParams.__dataclass_fields__) & set(StackExpertConfig.__dataclass_fields__)
        self.expert = StackBlocksExpert(StackExpertParams(**{k: getattr(config, k) for k in fields}))
        # No weights; one placeholder parameter keeps optimisers and device moves well-defined.
        self._placeholder = nn.Parameter(torch.zeros(1), requires_grad=False)

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        self.expert.reset()

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """MSE between the expert's action and the batch's (a measure, nothing to train)."""
        pred = self.select_action(batch)
        loss = torch.nn.functional.mse_loss(pred, batch[ACTION].to(pred))
        return loss, {"mse": loss.item()}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch)[:, None]

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        state = batch[OBS_STATE]
        env_state = batch[OBS_ENV_STATE]
        action = self.expert.act(state.detach().cpu().double().numpy(), env_state.detach().cpu().double().numpy())
        return torch.as_tensor(action, dtype=torch.float32, device=state.device)
