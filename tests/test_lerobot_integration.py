"""LeRobot integration through the real CLIs and registries (plugin discovery with no flags)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

BIN = Path(sys.executable).parent


def run_cli(name, *args, timeout=600):
    env = dict(os.environ, MUJOCO_GL="egl")
    return subprocess.run(
        [str(BIN / name), *args], capture_output=True, text=True, timeout=timeout, env=env
    )


@pytest.mark.parametrize("policy_type, env_type, good_action, wrong_env_dim", [
    ("grasp_expert", "grasp_cube", 8, 49), ("stack_expert", "stack_blocks", 5, 10)])
def test_expert_configs_refuse_another_layout(policy_type, env_type, good_action, wrong_env_dim):
    """A scripted expert declares the one layout it drives and names the env/option that gives it."""
    from lerobot.configs import FeatureType, PolicyFeature
    from lerobot.configs.policies import PreTrainedConfig

    import lerobot_grasp.plugin  # noqa: F401

    cfg = PreTrainedConfig.get_choice_class(policy_type)()
    cfg.validate_features()  # its own declared features
    assert cfg.action_feature.shape == (good_action,)
    cfg.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(good_action + 1,))}
    with pytest.raises(ValueError, match=f"{policy_type} emits {good_action}-D .*--env.action_mode="):
        cfg.validate_features()
    cfg = PreTrainedConfig.get_choice_class(policy_type)()
    cfg.input_features["observation.environment_state"] = PolicyFeature(type=FeatureType.ENV, shape=(wrong_env_dim,))
    with pytest.raises(ValueError, match=f"environment_state of --env.type={env_type}"):
        cfg.validate_features()
    del cfg.input_features["observation.environment_state"]
    with pytest.raises(ValueError, match="needs input features"):
        cfg.validate_features()


def test_registries_after_plugin_import():
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.configs import EnvConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()  # what every LeRobot CLI does first
    assert "grasp_cube" in EnvConfig.get_known_choices()
    assert "grasp_expert" in PreTrainedConfig.get_known_choices()
    cfg = EnvConfig.get_choice_class("grasp_cube")(obs_type="pixels_state", image_size=96)
    assert cfg.gym_id == "lerobot_grasp/GraspCube-v0"
    assert cfg.features["observation.images.front"].shape == (96, 96, 3)
    assert cfg.features["observation.environment_state"].shape == (10,)
    assert cfg.curriculum_level == 0 and cfg.action_mode == "joint_pos"
    settings = cfg.sim_settings()
    assert settings["type"] == "envhub" and settings["control_mode"] == "position"
    assert settings["kwargs"]["trust_remote_code"] and Path(settings["kwargs"]["hub_path"], "env.py").is_file()
    assert settings["action_names"][:2] == ["joint1.pos", "joint2.pos"] and settings["action_names"][-1] == "gripper.pos"
    assert settings["features"]["observation.images.wrist"] == (96, 96, 3)


def test_lerobot_make_env_steps_one_batched_simulation():
    """LeRobot 0.7's make_env builds ONE ManipulationVectorEnv for the batch (vector_env_fns), no autoreset."""
    import numpy as np
    from gymnasium.vector import AutoresetMode
    from lerobot.envs import make_env

    from lerobot_grasp.envs.configs import StackBlocksEnv
    from lerobot_grasp.envs.vector_env import ManipulationVectorEnv

    envs = make_env(StackBlocksEnv(episode_length=3), n_envs=3)
    env = envs["StackBlocks-v0"][0]
    try:
        d = env.descriptor
        assert d.control_mode == "delta" and d.robot_type == "franka_panda" and d.fps == 25
        assert d.action_feature.names == ("ee.dx", "ee.dy", "ee.dz", "ee.dyaw", "gripper.pos")
        state = next(f for f in d.features if f.name == "observation.state")
        assert state.names[:2] == ("joint1.pos", "joint2.pos") and state.names[-1] == "prev_action.gripper.pos"
        obs, info = env.reset(seed=[5, 6, 7])
        assert len(env._envs) == 1 and isinstance(env._envs[0], ManipulationVectorEnv)
        assert env._envs[0].metadata["autoreset_mode"] is AutoresetMode.DISABLED
        assert obs["observation.environment_state"].shape == (3, 49)
        # state-only: a preview frame for LeRobot's videos, rendered for the first preview_envs envs
        assert obs["observation.images.front"].shape == (3, 96, 96, 3) and obs["observation.images.front"][0].any()
        assert info["task"][0] == "Stack the green block on the red block, then the blue block on the green block."
        for _ in range(3):
            obs, reward, term, trunc, info = env.step(np.zeros((3, 5), dtype=np.float32))
        assert trunc.all() and set(info["metrics"]) == {"success", "grasp", "lift", "stack2", "stack3"}
        assert env.call("_max_episode_steps") == (3, 3, 3)
    finally:
        env.close()


def test_env_config_rejects_bad_values():
    from lerobot_grasp.envs.configs import EnvConfigError, GraspCubeEnv

    with pytest.raises(EnvConfigError, match="curriculum level"):
        GraspCubeEnv(curriculum_level=5)
    with pytest.raises(EnvConfigError, match="obs_type"):
        GraspCubeEnv(obs_type="rgb")
    with pytest.raises(EnvConfigError, match="state_layout"):
        GraspCubeEnv(state_layout="stacked")


def _eval_info(out: Path) -> dict:
    return json.loads((out / "eval_info.json").read_text())["overall"]


def test_lerobot_eval_expert_batched(tmp_path):
    out = tmp_path / "eval"
    proc = run_cli(
        "lerobot-eval", "--env.type=grasp_cube", "--policy.type=grasp_expert", "--env.curriculum_level=3",
        "--eval.n_episodes=4", "--eval.batch_size=4", "--env.render_height=120", "--env.render_width=160",
        f"--output_dir={out}",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    info = _eval_info(out)
    assert info["n_episodes"] == 4 and info["pc_success"] == 100.0
    videos = sorted((out / "videos").rglob("*.mp4"))
    assert len(videos) == 4 and all(v.stat().st_size > 1000 for v in videos)


def test_lerobot_eval_async_gym_workers(tmp_path):
    out = tmp_path / "eval_async"
    proc = run_cli(
        "lerobot-eval", "--env.type=grasp_cube", "--policy.type=grasp_expert", "--env.vectorization=gym",
        "--eval.use_async_envs=true", "--eval.n_episodes=2", "--eval.batch_size=2",
        "--env.render_height=96", "--env.render_width=128", f"--output_dir={out}",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert _eval_info(out)["pc_success"] == 100.0


def test_lerobot_eval_bad_level_is_a_clear_error(tmp_path):
    proc = run_cli(
        "lerobot-eval", "--env.type=grasp_cube", "--policy.type=grasp_expert", "--env.curriculum_level=9",
        "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={tmp_path / 'x'}",
    )
    assert proc.returncode != 0
    assert "curriculum level must be an integer in [0, 3]" in proc.stderr + proc.stdout


def test_names_line_up_across_sim_datasets_converter_and_robot():
    """One naming of observation.state / environment_state / action everywhere (sim and real line up)."""
    import json

    from lerobot.envs import make_env

    from lerobot_grasp.deploy.config import AdapterConfig
    from lerobot_grasp.deploy.convert import ConvertOptions, dataset_features
    from lerobot_grasp.deploy.robot import ACTION_NAMES, OBS_NAMES
    from lerobot_grasp.envs.configs import GraspCubeEnv

    repo = Path(__file__).resolve().parents[1]
    sample = json.loads((repo / "datasets/grasp_cube_expert_state/meta/info.json").read_text())["features"]
    converted = dataset_features(AdapterConfig.from_yaml(repo / "configs/deploy_panda_ros2.yaml"), ConvertOptions())
    env = make_env(GraspCubeEnv(state_layout="joined", preview_envs=0), n_envs=1)["GraspCube-v0"][0]
    try:
        d = env.descriptor
    finally:
        env.close()
    sim_state = list(next(f for f in d.features if f.name == "observation.state").names)
    for key in ("observation.state", "observation.environment_state", "action"):
        assert sample[key]["names"] == converted[key]["names"], key
    assert sim_state == sample["observation.state"]["names"] + sample["observation.environment_state"]["names"]
    assert sim_state == OBS_NAMES  # the panda_ros2 robot: one state vector, as LeRobot robots record it
    assert list(d.action_feature.names) == sample["action"]["names"] == ACTION_NAMES
    assert d.robot_type == "franka_panda"
    # ... and all of them are the contract's (envs/names.py layouts, the task's env_layout)
    from lerobot_grasp.datasets.features import dataset_features as sim_dataset_features
    from lerobot_grasp.envs.names import action_names, robot_layout
    from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeTask

    assert OBS_NAMES == robot_layout("joint_pos").names + GraspCubeTask.env_layout.names
    assert ACTION_NAMES == action_names("joint_pos")
    env = GraspCubeEnv(action_mode="joint_pos").make_batched(1, num_threads=1)
    try:
        recorded = sim_dataset_features(env, [], use_videos=False)
    finally:
        env.close()
    for key in ("observation.state", "observation.environment_state", "action"):
        assert recorded[key]["names"] == converted[key]["names"], key
        assert tuple(recorded[key]["shape"]) == tuple(converted[key]["shape"]) == (len(converted[key]["names"]),), key


def test_contract_layouts_line_up_every_consumer():
    """The layouts are what the env writes, and what the experts, the PPO model and the descriptor read."""
    import numpy as np

    from lerobot_grasp.envs.configs import GraspCubeEnv, StackBlocksEnv
    from lerobot_grasp.envs.names import Layout, robot_layout
    from lerobot_grasp.envs.robot import ACTION_MODES, action_dim, robot_state_dim
    from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeTask
    from lerobot_grasp.envs.tasks.stack_blocks import StackBlocksTask
    from lerobot_grasp.policies.experts import grasp_cube_expert as ge, stack_blocks_expert as se

    for mode in ACTION_MODES:
        layout = robot_layout(mode)
        assert layout.dim == robot_state_dim(mode) == 21 + action_dim(mode)
        assert layout.slice("prev_action") == slice(21, 21 + action_dim(mode))
    # The experts' slices are the layouts' (the values of the hand-written constants they replaced).
    assert (ge.Q, ge.GRIP, ge.CUBE_POS, ge.CUBE_QUAT) == (slice(0, 7), 14, slice(0, 3), slice(3, 7))
    assert (se.Q, se.GRIP, se.Q7, se.PREV_GRIP) == (slice(0, 7), 14, 6, robot_state_dim("ee_delta_pos_yaw") - 1)
    assert se.BLOCK_POS == [slice(13 * b, 13 * b + 3) for b in range(3)]
    assert se.BLOCK_QUAT == [slice(13 * b + 3, 13 * b + 7) for b in range(3)]
    assert (se.A_REL_TCP, se.A_REL_TARGET, se.A_ONEHOT, se.A_GRASPED) == (slice(39, 42), slice(42, 45), slice(45, 48), 48)
    assert GraspCubeTask.env_state_dim == 10 and StackBlocksTask.env_state_dim == 49
    # What the env writes has the layouts' sizes; the descriptor and the policy features name / size them so.
    for cfg, task in ((GraspCubeEnv(action_mode="joint_pos"), GraspCubeTask), (StackBlocksEnv(action_mode="ee_delta_pos_yaw"), StackBlocksTask)):
        env = cfg.make_batched(2, num_threads=1)
        try:
            obs, _ = env.reset(seed=[0, 1])
            assert env.controller.obs_layout.names == robot_layout(cfg.action_mode).names
            assert obs["agent_pos"].shape == (2, robot_layout(cfg.action_mode).dim)
            assert obs["environment_state"].shape == (2, task.env_layout.dim)
            np.testing.assert_array_equal(obs["agent_pos"][:, robot_layout(cfg.action_mode).slice("joint.pos")],
                                          env.sim.qpos[:, env.controller.arm_qadr])
        finally:
            env.close()
    # A part of the wrong size is refused with the layout spelled out.
    layout = Layout(("a", ["a.x", "a.y"]), ("b", ["b"]))
    assert layout.names == ["a.x", "a.y", "b"] and layout.dim == 3 and layout.index("b") == 2
    with pytest.raises(ValueError, match=r"parts of sizes \[2, 2\] do not match the layout \{'a': 2, 'b': 1\}"):
        layout.join(np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(KeyError, match="no component 'c'"):
        layout.slice("c")


def test_lerobot_eval_refuses_an_env_flag_that_contradicts_the_policy(tmp_path):
    proc = run_cli(
        "lerobot-eval", "--policy.path=policies/grasp_cube_ppo", "--env.type=grasp_cube", "--env.action_mode=joint_pos",
        "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={tmp_path / 'x'}", timeout=120,
    )
    assert proc.returncode != 0
    assert "drop --env.action_mode or pass --env.action_mode=ee_delta_pos_yaw" in proc.stderr
    assert "Traceback" not in proc.stderr
    proc = run_cli(
        "lerobot-eval", "--policy.path=policies/stack_blocks_ppo", "--env.type=grasp_cube",
        "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={tmp_path / 'y'}", timeout=120,
    )
    assert proc.returncode != 0 and "pass --env.type=stack_blocks" in proc.stderr


def test_env_takes_action_mode_and_cameras_from_a_policy_config(tmp_path, monkeypatch):
    """A policy dir without train_config.json: the env reads config.json's features."""
    from lerobot_grasp.envs.configs import GraspCubeEnv

    pol = tmp_path / "act"
    pol.mkdir()
    (pol / "config.json").write_text(json.dumps({
        "type": "act",
        "input_features": {"observation.state": {"type": "STATE", "shape": [29]},
                           "observation.images.front": {"type": "VISUAL", "shape": [3, 64, 64]}},
        "output_features": {"action": {"type": "ACTION", "shape": [8]}},
    }))
    monkeypatch.setattr(sys, "argv", ["lerobot-eval", f"--policy.path={pol}"])
    cfg = GraspCubeEnv()
    # cameras + the robot's 29-D state and no environment_state: a camera-only policy -> pixels
    assert (cfg.action_mode, cfg.obs_type, cfg.image_size) == ("joint_pos", "pixels", 64)
    # a policy trained on joined states (recorded from the sim robot) gets one 39-D observation.state
    (pol / "config.json").write_text(json.dumps({
        "type": "act", "input_features": {"observation.state": {"type": "STATE", "shape": [39]}},
        "output_features": {"action": {"type": "ACTION", "shape": [8]}},
    }))
    cfg = GraspCubeEnv()
    assert cfg.state_layout == "joined" and cfg.features["observation.state"].shape == (39,)
    assert "observation.environment_state" not in cfg.features
    # as the sim robot's env with a split-state policy: joined, and the env preprocessor splits it back
    monkeypatch.setattr(sys, "argv", ["lerobot-rollout", "--robot.type=sim", "--robot.env.type=grasp_cube",
                                      "--policy.path=policies/grasp_cube_ppo"])
    cfg = GraspCubeEnv()
    assert cfg.state_layout == "joined" and cfg.action_mode == "ee_delta_pos_yaw"
    pre, _ = cfg.get_env_processors()
    import torch
    out = pre({"observation.state": torch.arange(36.0)[None]})
    assert out["observation.state"].shape == (1, 26) and out["observation.environment_state"][0, 0] == 26.0


def test_cameras_may_be_added_to_a_state_policy(monkeypatch):
    """Recording a state policy's rollouts with cameras (the main job's step 4) is not a contradiction."""
    from lerobot_grasp.envs.configs import EnvConfigError, GraspCubeEnv

    monkeypatch.setattr(sys, "argv", ["lerobot-grasp-record", "--policy.path=policies/grasp_cube_ppo"])
    cfg = GraspCubeEnv(obs_type="pixels_state", image_size=64)
    assert (cfg.obs_type, cfg.image_size, cfg.action_mode) == ("pixels_state", 64, "ee_delta_pos_yaw")
    with pytest.raises(EnvConfigError, match="drop --env.action_mode"):
        GraspCubeEnv(action_mode="joint_pos")
