"""Processors of ``grasp_vision``: LeRobot's default pipeline (the model normalises its own inputs)."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_grasp.policies.grasp_vision.configuration_grasp_vision import GraspVisionConfig


def make_grasp_vision_pre_post_processors(
    config: GraspVisionConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
