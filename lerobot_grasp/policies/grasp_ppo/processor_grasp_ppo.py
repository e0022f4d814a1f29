"""Processors of ``grasp_ppo``: LeRobot's default pipeline.

Normalisation is IDENTITY here because the model carries its own running observation
normaliser (saved in ``model.safetensors``); the pipeline adds the batch dimension, renames and
moves tensors to the policy's device, as every LeRobot policy's does.
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_grasp.policies.grasp_ppo.configuration_grasp_ppo import GraspPPOConfig


def make_grasp_ppo_pre_post_processors(
    config: GraspPPOConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    return make_default_pre_post_processors(config, dataset_stats, normalizer_device=config.device)
