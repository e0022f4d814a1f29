"""DAgger (WIP): the student's loss on the teacher's labels falls; labels come from the privileged state."""

import pytest
import torch

import lerobot_grasp.plugin  # noqa: F401
from lerobot_grasp.envs.configs import GraspCubeEnv


def test_dagger_smoke():
    from lerobot.policies.factory import make_policy

    from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import GraspPPOPolicy
    from lerobot_grasp.policies.grasp_vision.configuration_grasp_vision import GraspVisionConfig
    from lerobot_grasp.rl.distill import DistillSettings, dagger

    teacher = GraspPPOPolicy.from_pretrained("policies/grasp_cube_ppo")
    teacher.eval()
    env_cfg = GraspCubeEnv(obs_type="pixels", image_size=32, action_mode="ee_delta_pos_yaw", curriculum_level=1,
                           visual_randomization="train")
    student = make_policy(GraspVisionConfig(conv_channels=[8, 16], num_keypoints=4, head_hidden_dims=[64], device="cpu"),
                          env_cfg=env_cfg)
    env = env_cfg.make_batched(4, autoreset=True, num_threads=1)
    try:
        hist = dagger(env, teacher, student, DistillSettings(num_envs=4, steps_per_iter=16, iterations=6, epochs_per_iter=4,
                                                             batch_size=64, buffer_size=1000, beta_decay_iters=3),
                      torch.optim.Adam(student.parameters(), lr=3e-3))
    finally:
        env.close()
    assert [h["beta"] for h in hist[:4]] == pytest.approx([1.0, 2 / 3, 1 / 3, 0.0])
    assert hist[-1]["buffer"] == 6 * 16 * 4
    assert hist[-1]["loss"] < hist[0]["loss"]
