"""Processors of ``grasp_expert``: LeRobot's default pipeline (identity normalisation)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_grasp.policies.grasp_expert.configuration_grasp_expert import GraspExpertConfig


def make_grasp_expert_pre_post_processors(
    config: GraspExpertConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
