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


def test_registries_after_plugin_import():
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.envs.configs import EnvConfig
    from lerobot.utils.import_utils import register_third_party_plugins

    register_third_party_plugins()  # what every LeRobot CLI does first
    assert "grasp_cube" in EnvConfig.get_known_choices()
    assert "grasp_expert" in PreTrainedConfig.get_known_choices()
    cfg = EnvConfig.get_choice_class("grasp_cube")(obs_type="pixels_state", image_size=96)
    assert cfg.gym_id == "lerobot_grasp/GraspCube-v0"
    assert cfg.features["pixels/front"].shape == (96, 96, 3)
    assert cfg.features_map["pixels/wrist"] == "observation.images.wrist"
    assert cfg.features_map["environment_state"] == "observation.environment_state"
    assert cfg.curriculum_level == 0


def test_env_config_rejects_bad_values():
    from lerobot_grasp.envs.configs import GraspCubeEnv

    with pytest.raises(ValueError, match="curriculum level"):
        GraspCubeEnv(curriculum_level=5)
    with pytest.raises(ValueError, match="obs_type"):
        GraspCubeEnv(obs_type="rgb")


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
