"""DAgger distillation (issue 17): the loop learns the teacher's labels, and the CLI resumes exactly."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

import lerobot_grasp.plugin  # noqa: F401
from cli_helpers import REPO
from lerobot_grasp.envs.configs import GraspCubeEnv

TINY_ENV = ["--env.image_size=32", "--env.episode_length=12"]
TINY_POLICY = ["--policy.conv_channels=[8,16]", "--policy.num_keypoints=4", "--policy.head_hidden_dims=[32]"]
TINY = ["--num_envs=4", "--updates_per_iter=3", "--batch_size=32", "--buffer_size=90", "--beta_decay_iters=2",
        "--num_threads=1", "--save_freq=1", *TINY_ENV, *TINY_POLICY]


def test_dagger_labels_come_from_the_privileged_state_and_the_loss_falls():
    from lerobot.policies.factory import make_policy

    from lerobot_grasp.policies.grasp_ppo.modeling_grasp_ppo import GraspPPOPolicy
    from lerobot_grasp.policies.grasp_vision.configuration_grasp_vision import GraspVisionConfig
    from lerobot_grasp.rl.distill import DistillSettings, dagger

    teacher = GraspPPOPolicy.from_pretrained("policies/grasp_cube_ppo")
    teacher.eval()
    env_cfg = GraspCubeEnv(obs_type="pixels", image_size=32, action_mode="ee_delta_pos_yaw", episode_length=16,
                           visual_randomization="train")
    student = make_policy(GraspVisionConfig(conv_channels=[8, 16], num_keypoints=4, head_hidden_dims=[64], device="cpu"),
                          env_cfg=env_cfg)
    env = env_cfg.make_batched(4, autoreset=True, num_threads=1)
    try:
        hist = dagger(env, teacher, student, DistillSettings(num_envs=4, iterations=6, updates_per_iter=20,
                                                             batch_size=64, buffer_size=1000, beta_decay_iters=3,
                                                             levels=[1, 2]),
                      torch.optim.Adam(student.parameters(), lr=3e-3))
    finally:
        env.close()
    assert [h["beta"] for h in hist[:4]] == pytest.approx([1.0, 2 / 3, 1 / 3, 0.0])
    assert hist[0]["teacher_envs"] == 4 and hist[0]["student_success"] is None  # beta = 1: the teacher drives all
    assert hist[-1]["teacher_envs"] == 0 and hist[-1]["student_success"] is not None
    assert hist[-1]["buffer"] == 6 * 16 * 4
    assert hist[-1]["loss"] < hist[0]["loss"]


def test_settings_refuse_bad_values():
    from lerobot_grasp.rl.distill import DistillSettings

    with pytest.raises(ValueError, match="levels must be curriculum levels"):
        DistillSettings(levels=[7]).validate(4)
    with pytest.raises(ValueError, match="beta_min"):
        DistillSettings(beta_min=1.5).validate(4)


def _distill(out, *args, timeout=600):
    proc = subprocess.run([sys.executable, "-m", "lerobot_grasp.scripts.distill", f"--output_dir={out}", *args],
                          capture_output=True, text=True, timeout=timeout, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def _weights(run):
    return load_file(str(run / "checkpoints" / "last" / "pretrained_model" / "model.safetensors"))


def test_distill_cli_resumes_exactly_and_writes_its_curve(tmp_path):
    straight, split = tmp_path / "straight", tmp_path / "split"
    proc = _distill(straight, "--iterations=3", *TINY)
    assert "distill" in proc.stderr and "3/3" in proc.stderr  # the progress bar
    _distill(split, "--iterations=2", *TINY)
    # interrupted after 2 iterations; a resumed run reads its saved config (the tiny sizes) and data
    proc = _distill(split, "--resume=true", "--iterations=3")
    assert "resumed from" in proc.stderr and "at iteration 2" in proc.stderr
    a, b = _weights(straight), _weights(split)
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    hist_a = json.loads((straight / "history.json").read_text())
    hist_b = json.loads((split / "history.json").read_text())
    strip = ("collect_s", "fit_s", "wall_s")
    assert [{k: v for k, v in h.items() if k not in strip} for h in hist_a] == \
        [{k: v for k, v in h.items() if k not in strip} for h in hist_b]
    assert (split / "learning_curve.png").stat().st_size > 10_000
    # the ring holds 90 frames < 2 iterations of 4 envs x 12 steps: iteration 0's chunk is gone
    assert sorted(p.name for p in (split / "data").glob("*.npz")) == ["000001.npz", "000002.npz"]
    pm = split / "checkpoints" / "last" / "pretrained_model"
    cfg = json.loads((pm / "config.json").read_text())
    assert cfg["type"] == "grasp_vision" and "observation.environment_state" not in cfg["input_features"]


def test_distill_cli_refuses_a_run_it_would_overwrite_and_a_broken_buffer(tmp_path):
    run = tmp_path / "run"
    _distill(run, "--iterations=1", *TINY)
    proc = subprocess.run([sys.executable, "-m", "lerobot_grasp.scripts.distill", f"--output_dir={run}",
                           "--iterations=1", *TINY], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode != 0 and "already holds a run" in proc.stderr and "--resume=true" in proc.stderr
    (run / "data" / "000000.npz").write_bytes(b"truncated")
    proc = subprocess.run([sys.executable, "-m", "lerobot_grasp.scripts.distill", f"--output_dir={run}",
                           "--resume=true", "--iterations=2"], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode != 0 and "000000.npz is unreadable" in proc.stderr and "Traceback" not in proc.stderr


def test_distill_cli_refuses_a_state_env():
    proc = subprocess.run([sys.executable, "-m", "lerobot_grasp.scripts.distill", "--env.obs_type=state",
                           "--iterations=1"], capture_output=True, text=True, timeout=300, cwd=REPO)
    assert proc.returncode != 0 and "--env.obs_type=pixels" in proc.stderr and "Traceback" not in proc.stderr


def test_buffer_ring_keeps_the_newest_frames():
    from lerobot_grasp.rl.distill import Buffer

    buf = Buffer(5, {"front": (2, 2, 3)}, 1, 1)
    for start in (0, 3, 6):
        k = 3
        buf.put(start, {"front": np.full((k, 2, 2, 3), start, np.uint8)},
                np.arange(start, start + k, dtype=np.float32)[:, None], np.zeros((k, 1), np.float32))
    assert buf.total == 9 and buf.n == 5
    assert sorted(buf.state[:, 0].tolist()) == [4, 5, 6, 7, 8]
