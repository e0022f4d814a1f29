"""A scripted expert behind LeRobot's policy interface (shared by grasp_expert and stack_expert)."""

from __future__ import annotations

import torch
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from torch import Tensor, nn


class ScriptedExpertMixin:
    """``PreTrainedPolicy`` methods for a weightless expert with ``act(state, env_state)``.

    Use as ``class XPolicy(ScriptedExpertMixin, PreTrainedPolicy)`` and call
    ``self._init_expert(expert)`` in ``__init__``.
    """

    def _init_expert(self, expert) -> None:
        self.expert = expert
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
