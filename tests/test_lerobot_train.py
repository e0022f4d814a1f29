"""lerobot-train (LeRobot's own CLI) with our configs on the shipped demonstrations, tiny sizes."""

import json
import os
import subprocess
import sys
from pathlib import Path

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]


def lerobot_train(*args, timeout=600):
    return subprocess.run([str(BIN / "lerobot-train"), *args], capture_output=True, text=True, timeout=timeout,
                          cwd=REPO, env=dict(os.environ, MUJOCO_GL="egl"))


def _eval_ran(out: Path, step: int) -> None:
    videos = sorted((out / "eval" / f"videos_step_{step:06d}").rglob("*.mp4"))
    assert videos, f"no env evaluation at step {step} in {out}"


# two steps of batch 2, one 20-step env evaluation at step 2, small renders: the pipeline, not a policy
TINY_IMAGE_RUN = ["--steps=2", "--batch_size=2", "--env_eval_freq=2", "--save_freq=2", "--eval.n_episodes=1",
                  "--eval.batch_size=1", "--num_workers=0", "--log_freq=1", "--policy.device=cpu",
                  "--env.episode_length=20", "--env.render_height=48", "--env.render_width=64"]
IMAGE_FEATURES = {"observation.state", "observation.environment_state", "observation.images.front",
                  "observation.images.wrist"}


def _train_tiny_image_policy(config: str, out: Path, *policy_args: str) -> dict:
    """lerobot-train on the camera demos with a tiny policy; returns the saved policy config."""
    proc = lerobot_train(f"--config_path={config}", *TINY_IMAGE_RUN, *policy_args, f"--output_dir={out}")
    assert proc.returncode == 0, proc.stderr[-4000:]
    pretrained = out / "checkpoints" / "last" / "pretrained_model"
    assert (pretrained / "model.safetensors").is_file()
    _eval_ran(out, 2)
    _lerobot_eval_by_path_alone(pretrained, out / "eval_by_path")
    return json.loads((pretrained / "config.json").read_text())


def _lerobot_eval_by_path_alone(pretrained: Path, out: Path) -> None:
    """lerobot-eval --policy.path=P --env.type=grasp_cube: the env takes the policy's cameras, size, mode."""
    proc = subprocess.run(
        [str(BIN / "lerobot-eval"), f"--policy.path={pretrained}", "--env.type=grasp_cube", "--env.episode_length=10",
         "--eval.n_episodes=1", "--eval.batch_size=1", f"--output_dir={out}"],
        capture_output=True, text=True, timeout=600, cwd=REPO, env=dict(os.environ, MUJOCO_GL="egl"))
    assert proc.returncode == 0, proc.stderr[-4000:]
    assert json.loads((out / "eval_info.json").read_text())["overall"]["n_episodes"] == 1


def test_act_config_trains_on_image_demos_and_evaluates_in_grasp_cube(tmp_path):
    cfg = _train_tiny_image_policy(
        "configs/act_grasp_cube.yaml", tmp_path / "act", "--policy.dim_model=32", "--policy.dim_feedforward=64",
        "--policy.n_heads=2", "--policy.n_encoder_layers=1", "--policy.chunk_size=10", "--policy.n_action_steps=10")
    assert cfg["type"] == "act"
    assert set(cfg["input_features"]) == IMAGE_FEATURES
    assert cfg["input_features"]["observation.images.front"]["shape"] == [3, 96, 96]


def test_camera_only_act_config_never_reads_the_cube_pose(tmp_path):
    """configs/act_grasp_cube_pixels.yaml: cameras + proprioception; lerobot-eval by path alone builds
    the env with obs_type=pixels (no observation.environment_state anywhere)."""
    cfg = _train_tiny_image_policy(
        "configs/act_grasp_cube_pixels.yaml", tmp_path / "act_pix", "--policy.dim_model=32", "--policy.dim_feedforward=64",
        "--policy.n_heads=2", "--policy.n_encoder_layers=1", "--policy.chunk_size=10", "--policy.n_action_steps=10")
    assert set(cfg["input_features"]) == IMAGE_FEATURES - {"observation.environment_state"}
    train = json.loads((tmp_path / "act_pix" / "checkpoints" / "last" / "pretrained_model" / "train_config.json").read_text())
    assert train["env"]["obs_type"] == "pixels"
    from lerobot_grasp.envs.policy_contract import declared_by_policy

    pretrained = tmp_path / "act_pix" / "checkpoints" / "last" / "pretrained_model"
    (pretrained / "train_config.json").unlink()  # a policy trained elsewhere: read from its features alone
    assert declared_by_policy("grasp_cube", pretrained)[0]["obs_type"] == "pixels"
    _lerobot_eval_by_path_alone(pretrained, tmp_path / "eval_features_only")


def test_diffusion_config_trains_on_image_demos_and_evaluates_in_grasp_cube(tmp_path):
    cfg = _train_tiny_image_policy(
        "configs/diffusion_grasp_cube.yaml", tmp_path / "dp", "--policy.down_dims=[16,32]", "--policy.horizon=8",
        "--policy.n_action_steps=4", "--policy.diffusion_step_embed_dim=16", "--policy.spatial_softmax_num_keypoints=8")
    assert cfg["type"] == "diffusion" and cfg["n_obs_steps"] == 2 and cfg["crop_shape"] == [84, 84]
    assert set(cfg["input_features"]) == IMAGE_FEATURES


def test_grasp_ppo_bc_config_then_ppo_fine_tune_from_the_pretrained_dir(tmp_path):
    out = tmp_path / "bc"
    proc = lerobot_train(
        "--config_path=configs/grasp_ppo_bc_grasp_cube.yaml", "--steps=30", "--env_eval_freq=30", "--save_freq=30",
        "--eval.n_episodes=2", "--eval.batch_size=2", "--num_workers=0", "--log_freq=10",
        "--env.render_height=48", "--env.render_width=64", f"--output_dir={out}",
    )
    assert proc.returncode == 0, proc.stderr[-4000:]
    _eval_ran(out, 30)
    pretrained = out / "checkpoints" / "last" / "pretrained_model"
    # the BC'd actor starts a PPO run (lerobot-grasp-train --policy.path=...), in process
    from lerobot.configs.policies import PreTrainedConfig
    from safetensors.torch import load_file

    import lerobot_grasp.plugin  # noqa: F401
    from lerobot_grasp.envs.configs import GraspCubeEnv
    from lerobot_grasp.scripts.train import TrainPPOConfig, train

    weights = load_file(str(pretrained / "model.safetensors"))
    assert 29 * 256 < weights["model.obs_norm.count"].item() <= 30 * 256  # BC folded the demo batches into the normaliser
    policy = PreTrainedConfig.from_pretrained(str(pretrained))
    policy.pretrained_path = pretrained
    policy.push_to_hub, policy.repo_id = True, "tester/bc_then_ppo"  # --policy.push_to_hub / --policy.repo_id
    cfg = TrainPPOConfig(env=GraspCubeEnv(action_mode="joint_pos"), policy=policy, num_envs=8, max_iterations=1,
                         eval_freq=0, output_dir=tmp_path / "ppo", progress_bar=False)
    cfg.validate()
    last = train(cfg)
    tuned = load_file(str(last / "pretrained_model" / "model.safetensors"))
    assert tuned["model.obs_norm.count"].item() > weights["model.obs_norm.count"].item()
    assert not all((tuned[k] == weights[k]).all() for k in weights if k.startswith("model.actor"))
    from conftest import HUB

    files = HUB.hub.repos[("model", "tester/bc_then_ppo")].commits[-1][1]
    assert {"config.json", "model.safetensors", "policy_preprocessor.json", "README.md"} <= set(files)
    card = files["README.md"].decode()
    assert "final curriculum level" in card and "## Produced by" in card and "joint_pos" in card

