"""``--policy.type=grasp_vision``: a CNN over the front + wrist cameras and the robot's proprioception.

The camera-only student of issue 17: distilled from the state PPO teacher by DAgger
(``lerobot-grasp-distill``), evaluated by ``lerobot-eval --env.obs_type=pixels``.  Inputs: every
``observation.images.*`` feature (float CHW in [0, 1], as LeRobot's env preprocessing gives them)
and ``observation.state``; never ``observation.environment_state``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig
from lerobot.utils.constants import OBS_ENV_STATE, OBS_IMAGES, OBS_STATE

from lerobot_grasp.policies.common import SingleStepPolicyConfig, identity_normalization


@PreTrainedConfig.register_subclass("grasp_vision")
@dataclass
class GraspVisionConfig(SingleStepPolicyConfig, PreTrainedConfig):
    #: Channels of the convolutional encoder's layers (one encoder per camera, 3x3 stride-2 convs;
    #: sized to train on 2 CPU cores: 0.2 s per 256-sample step at 64x64).
    conv_channels: list[int] = field(default_factory=lambda: [16, 32, 64, 64])
    #: Spatial-softmax keypoints per camera (the encoder's output: 2 coordinates each).
    num_keypoints: int = 32
    head_hidden_dims: list[int] = field(default_factory=lambda: [256, 256])
    learning_rate: float = 3e-4
    #: Random shift of each image by up to this many pixels during training (DrQ-style augmentation).
    augment_shift_px: int = 4
    normalization_mapping: dict[str, NormalizationMode] = field(default_factory=identity_normalization)
    push_to_hub: bool = False

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.conv_channels or any(c <= 0 for c in self.conv_channels):
            raise ValueError(f"grasp_vision: conv_channels must be positive, got {self.conv_channels}")
        if self.num_keypoints <= 0 or any(d <= 0 for d in self.head_hidden_dims):
            raise ValueError("grasp_vision: num_keypoints and head_hidden_dims must be positive")
        if self.augment_shift_px < 0:
            raise ValueError(f"grasp_vision: augment_shift_px must be >= 0, got {self.augment_shift_px}")

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(lr=self.learning_rate, weight_decay=0.0)

    def get_scheduler_preset(self):
        return None

    @property
    def image_keys(self) -> list[str]:
        return sorted(k for k in self.input_features if k.startswith(f"{OBS_IMAGES}."))

    def validate_features(self) -> None:
        if OBS_ENV_STATE in self.input_features:
            raise ValueError("grasp_vision reads cameras + proprioception only: drop observation.environment_state "
                             "(use --env.obs_type=pixels)")
        if not self.image_keys:
            raise ValueError("grasp_vision needs camera inputs (observation.images.*): use --env.obs_type=pixels")
        if OBS_STATE not in self.input_features:
            raise ValueError(f"grasp_vision needs the input feature {OBS_STATE!r}")
        if self.action_feature is None:
            raise ValueError("grasp_vision needs an output feature 'action'")
