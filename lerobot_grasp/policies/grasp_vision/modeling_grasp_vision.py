"""The ``grasp_vision`` model: per-camera CNN + spatial softmax, proprioception MLP, action head."""

from __future__ import annotations

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn

from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import RunningNorm, mlp
from lerobot_grasp.policies.grasp_vision.configuration_grasp_vision import GraspVisionConfig


class SpatialSoftmax(nn.Module):
    """Expected (x, y) image coordinates of ``k`` learned keypoint maps (Levine et al. 2016)."""

    def __init__(self, channels: int, k: int) -> None:
        super().__init__()
        self.proj = nn.Conv2d(channels, k, 1)

    def forward(self, x: Tensor) -> Tensor:
        b, _, h, w = x.shape
        att = torch.softmax(self.proj(x).flatten(2), dim=-1).view(b, -1, h, w)
        ys = torch.linspace(-1, 1, h, device=x.device, dtype=x.dtype)
        xs = torch.linspace(-1, 1, w, device=x.device, dtype=x.dtype)
        return torch.cat([(att.sum(2) * xs).sum(-1), (att.sum(3) * ys).sum(-1)], dim=1)


class CameraEncoder(nn.Module):
    def __init__(self, cfg: GraspVisionConfig) -> None:
        super().__init__()
        layers, c_in = [], 3
        for c in cfg.conv_channels:
            layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.GroupNorm(8 if c % 8 == 0 else 1, c), nn.ELU()]
            c_in = c
        self.conv = nn.Sequential(*layers)
        self.keypoints = SpatialSoftmax(c_in, cfg.num_keypoints)

    def forward(self, img: Tensor) -> Tensor:
        return self.keypoints(self.conv(img * 2.0 - 1.0))


def random_shift(img: Tensor, pad: int) -> Tensor:
    """DrQ's augmentation: pad by replication, crop back at a random offset per sample."""
    if pad == 0:
        return img
    b, _, h, w = img.shape
    padded = nn.functional.pad(img, (pad, pad, pad, pad), mode="replicate")
    dx = torch.randint(0, 2 * pad + 1, (b,), device=img.device)
    dy = torch.randint(0, 2 * pad + 1, (b,), device=img.device)
    rows = (dy[:, None] + torch.arange(h, device=img.device))[:, None, :, None]  # (b, 1, h, 1)
    cols = (dx[:, None] + torch.arange(w, device=img.device))[:, None, None, :]  # (b, 1, 1, w)
    chans = torch.arange(img.shape[1], device=img.device)[None, :, None, None]
    return padded[torch.arange(b, device=img.device)[:, None, None, None], chans, rows, cols]


class GraspVisionPolicy(PreTrainedPolicy):
    config_class = GraspVisionConfig
    name = "grasp_vision"

    def __init__(self, config: GraspVisionConfig, **kwargs) -> None:
        super().__init__(config)
        config.validate_features()
        self.image_keys = config.image_keys
        self.encoders = nn.ModuleDict({k.replace(".", "_"): CameraEncoder(config) for k in self.image_keys})
        state_dim = config.input_features[OBS_STATE].shape[0]
        self.state_norm = RunningNorm(state_dim)
        self.action_dim = config.action_feature.shape[0]
        feat = 2 * config.num_keypoints * len(self.image_keys) + state_dim
        self.head = mlp(feat, config.head_hidden_dims, self.action_dim, "elu")

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        pass

    def _features(self, batch: dict[str, Tensor], augment: bool) -> Tensor:
        missing = [k for k in (*self.image_keys, OBS_STATE) if k not in batch]
        if missing:
            raise KeyError(f"grasp_vision: batch lacks {missing}")
        parts = []
        for k in self.image_keys:
            img = batch[k].float()
            if img.ndim == 5:  # (B, 1, C, H, W)
                img = img[:, 0]
            if augment:
                img = random_shift(img, self.config.augment_shift_px)
            parts.append(self.encoders[k.replace(".", "_")](img))
        state = batch[OBS_STATE].float()
        if state.ndim == 3:
            state = state[:, 0]
        if not torch.isfinite(state).all():
            raise ValueError("grasp_vision: observation.state contains NaN or inf")
        parts.append(self.state_norm(state))
        return torch.cat(parts, dim=-1)

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Imitation of the labelled actions (the teacher's, in DAgger): mean squared error."""
        if self.training:
            state = batch[OBS_STATE].float()
            self.state_norm.update(state.reshape(-1, state.shape[-1]))
        target = batch[ACTION].float()
        if target.ndim == 3:
            target = target[:, 0]
        pred = self.head(self._features(batch, augment=self.training))
        loss = torch.mean((pred - target) ** 2)
        return loss, {"mse": loss.item()}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.select_action(batch)[:, None]

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return torch.clamp(self.head(self._features(batch, augment=False)), -1.0, 1.0)
