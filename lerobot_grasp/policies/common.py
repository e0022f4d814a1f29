"""Pieces shared by lerobot_grasp's policy configs."""

from __future__ import annotations

from lerobot.configs import NormalizationMode


def identity_normalization() -> dict[str, NormalizationMode]:
    """Normalisation mapping for policies that normalise inside the model (or need none)."""
    return {k: NormalizationMode.IDENTITY for k in ("VISUAL", "STATE", "ENV", "ACTION")}


class SingleStepPolicyConfig:
    """Mixin: a policy that reads the current observation and emits one action (no deltas)."""

    @property
    def observation_delta_indices(self):
        return None

    @property
    def action_delta_indices(self):
        return None

    @property
    def reward_delta_indices(self):
        return None
