"""``obs_type=pixels``: front + wrist cameras + proprioception only, for both tasks and through LeRobot."""

import json

import numpy as np
import pytest

import lerobot_grasp.plugin  # noqa: F401
from lerobot_grasp.envs.configs import GraspCubeEnv, StackBlocksEnv
from lerobot_grasp.envs.names import robot_layout
from lerobot_grasp.envs.robot import robot_state_dim


@pytest.mark.parametrize("cfg_cls", [GraspCubeEnv, StackBlocksEnv])
def test_pixels_observation_is_cameras_and_proprioception(cfg_cls):
    cfg = cfg_cls(obs_type="pixels", image_size=32, action_mode="ee_delta_pos_yaw")
    assert set(cfg.features) == {"action", "observation.state", "observation.images.front", "observation.images.wrist"}
    assert cfg.features["observation.state"].shape == (robot_state_dim("ee_delta_pos_yaw"),)
    settings = cfg.sim_settings()
    assert "observation.environment_state" not in settings["features"]
    assert settings["state_names"] == robot_layout("ee_delta_pos_yaw").names  # nothing else in the state
    env = cfg.make_batched(2, num_threads=1)
    try:
        obs, _ = env.reset(seed=3)
        assert set(obs) == {"agent_pos", "pixels"} and set(obs["pixels"]) == {"front", "wrist"}
        assert obs["agent_pos"].shape == (2, robot_state_dim("ee_delta_pos_yaw"))
        assert obs["pixels"]["front"].shape == (2, 32, 32, 3) and obs["pixels"]["front"].std() > 5
        assert env.observation_space["agent_pos"].shape == obs["agent_pos"].shape
        assert "environment_state" not in env.single_observation_space.spaces
        # the privileged state (teachers, experts) is there, off the observation
        priv = env.privileged_observation()
        np.testing.assert_array_equal(priv["agent_pos"], obs["agent_pos"])
        assert priv["environment_state"].shape == (2, env._task.env_state_dim)
        obs2, *_ = env.step(np.zeros((2, env.action_dim)))
        assert set(obs2) == {"agent_pos", "pixels"}
    finally:
        env.close()
    # the sim robot's joined layout has no object state to join either
    joined = cfg_cls(obs_type="pixels", image_size=32, action_mode="ee_delta_pos_yaw", state_layout="joined")
    assert joined.features["observation.state"].shape == (robot_state_dim("ee_delta_pos_yaw"),)
    env = joined.make_batched(1, num_threads=1, joined_state=True)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["agent_pos"].shape == (1, robot_state_dim("ee_delta_pos_yaw"))
    finally:
        env.close()


def test_a_camera_only_policy_selects_pixels(tmp_path):
    """A policy whose inputs are cameras + the robot's state (no environment_state) -> obs_type=pixels."""
    from lerobot_grasp.envs.policy_contract import declared_by_policy

    feats = {"observation.state": {"type": "STATE", "shape": [29]},
             "observation.images.front": {"type": "VISUAL", "shape": [3, 64, 64]},
             "observation.images.wrist": {"type": "VISUAL", "shape": [3, 64, 64]}}
    (tmp_path / "config.json").write_text(json.dumps({"type": "act", "input_features": feats,
                                                      "output_features": {"action": {"type": "ACTION", "shape": [8]}}}))
    out, _ = declared_by_policy("grasp_cube", tmp_path)
    assert (out["obs_type"], out["image_size"], out["action_mode"]) == ("pixels", 64, "joint_pos")
    feats["observation.environment_state"] = {"type": "ENV", "shape": [10]}
    (tmp_path / "config.json").write_text(json.dumps({"type": "act", "input_features": feats,
                                                      "output_features": {"action": {"type": "ACTION", "shape": [8]}}}))
    assert declared_by_policy("grasp_cube", tmp_path)[0]["obs_type"] == "pixels_state"


def test_camera_only_recording_of_the_expert_ends_after_success(tmp_path):
    """lerobot-grasp-record (its config and entry function) with --env.obs_type=pixels: the expert acts on
    the privileged state, the dataset holds cameras + proprioception only, and each episode ends
    0.4 s after its first success (--stop_after_success_s)."""
    from lerobot_grasp.policies.grasp_expert.configuration_grasp_expert import GraspExpertConfig
    from lerobot_grasp.scripts.record import DatasetRecordConfig, RecordConfig, record

    root = tmp_path / "ds"
    cfg = GraspCubeEnv(obs_type="pixels", image_size=32, curriculum_level=0)
    rc = RecordConfig(env=cfg, policy=GraspExpertConfig(), num_episodes=2, num_envs=2, seed=11, num_threads=1,
                      dataset=DatasetRecordConfig(repo_id="local/pix", root=root, video=False),
                      stop_after_success_s=0.4, progress_bar=False)
    rc.validate()
    summary = record(rc)
    assert summary["successes"] == 2
    info = json.loads((root / "meta" / "info.json").read_text())
    assert "observation.environment_state" not in info["features"]
    assert {"observation.images.front", "observation.images.wrist", "observation.state"} <= set(info["features"])
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset("local/pix", root=root)
    for ep in range(2):
        idx = [i for i in range(ds.num_frames) if int(ds[i]["episode_index"]) == ep]
        succ = [bool(ds[i]["next.success"]) for i in idx]
        first = succ.index(True)
        assert len(idx) == first + 1 + 10 < cfg.episode_length  # 0.4 s = 10 steps after the first success
        assert bool(ds[idx[-1]]["next.done"])
