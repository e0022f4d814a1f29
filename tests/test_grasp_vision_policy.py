"""``--policy.type=grasp_vision``: the camera-only student as a LeRobot policy (build, train step, save/load, lerobot-eval)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

import lerobot_grasp.plugin  # noqa: F401
from lerobot_grasp.envs.configs import GraspCubeEnv

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]


def _policy(env_cfg):
    from lerobot.policies.factory import make_policy

    from lerobot_grasp.policies.grasp_vision.configuration_grasp_vision import GraspVisionConfig

    return make_policy(GraspVisionConfig(conv_channels=[8, 16], num_keypoints=4, head_hidden_dims=[32], device="cpu"),
                       env_cfg=env_cfg)


def _batch(obs):
    from lerobot.envs.utils import preprocess_observation

    return preprocess_observation(obs)


def test_builds_trains_and_round_trips(tmp_path):
    env_cfg = GraspCubeEnv(obs_type="pixels", image_size=32, action_mode="ee_delta_pos_yaw")
    policy = _policy(env_cfg)
    env = env_cfg.make_batched(4, num_threads=1)
    try:
        obs, _ = env.reset(seed=0)
    finally:
        env.close()
    batch = _batch(obs)
    assert "observation.environment_state" not in batch
    batch["action"] = torch.zeros(4, 5)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-2)
    policy.train()
    losses = []
    target = torch.linspace(-0.5, 0.5, 5).expand(4, 5)
    batch["action"] = target
    for _ in range(30):
        loss, info = policy.forward(batch)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.2 * losses[0]  # it can fit labelled actions
    policy.eval()
    a = policy.select_action(batch)
    assert a.shape == (4, 5) and torch.all(a.abs() <= 1)
    policy.save_pretrained(tmp_path / "p")
    from lerobot_grasp.policies.grasp_vision.modeling_grasp_vision import GraspVisionPolicy

    again = GraspVisionPolicy.from_pretrained(tmp_path / "p")
    torch.testing.assert_close(again.select_action(batch), a)


def test_refuses_the_cube_pose_as_input():
    with pytest.raises(ValueError, match="cameras \\+ proprioception only"):
        _policy(GraspCubeEnv(obs_type="pixels_state", image_size=32, action_mode="ee_delta_pos_yaw"))


def test_lerobot_eval_runs_it_by_path_alone(tmp_path):
    env_cfg = GraspCubeEnv(obs_type="pixels", image_size=32, action_mode="ee_delta_pos_yaw")
    policy = _policy(env_cfg)
    policy.save_pretrained(tmp_path / "p")
    from lerobot.policies.factory import make_pre_post_processors

    pre, post = make_pre_post_processors(policy.config)
    pre.save_pretrained(tmp_path / "p")
    post.save_pretrained(tmp_path / "p")
    proc = subprocess.run(
        [str(BIN / "lerobot-eval"), f"--policy.path={tmp_path / 'p'}", "--env.type=grasp_cube", "--env.episode_length=5",
         "--eval.n_episodes=2", "--eval.batch_size=2", f"--output_dir={tmp_path / 'eval'}"],
        capture_output=True, text=True, timeout=600, cwd=REPO, env=dict(os.environ, MUJOCO_GL="egl"))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert json.loads((tmp_path / "eval" / "eval_info.json").read_text())["overall"]["n_episodes"] == 2
