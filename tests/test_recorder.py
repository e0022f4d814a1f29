"""lerobot-grasp-record: real MuJoCo rollouts into real LeRobotDataset v3 folders.

Crash safety is tested by SIGKILLing the real CLI mid-recording and loading what is left.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

BIN = Path(sys.executable).parent
REPO = Path(__file__).resolve().parents[1]


def run_cli(*args, timeout=300):
    env = dict(os.environ, MUJOCO_GL="egl")
    return subprocess.run([str(BIN / "lerobot-grasp-record"), *args], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=REPO)


def load(root, repo_id="test/rec"):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(repo_id, root=root, video_backend="pyav")


def record_in_process(root, n=2, num_envs=2, cameras=False, resume=False, level=0, policy="grasp_expert",
                      push_to_hub=False, repo_id="test/rec", **env_kw):
    """The CLI's code path without a new interpreter (LeRobot import costs ~10 s)."""
    from lerobot.configs.policies import PreTrainedConfig

    import lerobot_grasp.plugin  # noqa: F401
    from lerobot_grasp.envs.configs import GraspCubeEnv
    from lerobot_grasp.scripts.record import DatasetRecordConfig, RecordConfig, record

    cfg = RecordConfig(
        env=GraspCubeEnv(obs_type="pixels_state" if cameras else "state", image_size=32, curriculum_level=level,
                         **env_kw),
        policy=PreTrainedConfig.get_choice_class(policy)(device="cpu"),
        dataset=DatasetRecordConfig(repo_id=repo_id, root=Path(root)),
        num_episodes=n, num_envs=num_envs, resume=resume, progress_bar=False, push_to_hub=push_to_hub,
    )
    return record(cfg)


@pytest.fixture(scope="module")
def camera_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec") / "cams"
    summary = record_in_process(root, n=3, num_envs=2, cameras=True, level=1)
    return root, summary


def test_camera_recording_loads_with_features_and_episode_metadata(camera_dataset):
    from lerobot_grasp.datasets.recorder import SIDECAR, load_episode_table

    root, summary = camera_dataset
    assert summary["episodes"] == 3 and summary["successes"] == 3
    ds = load(root)
    assert ds.num_episodes == 3 and ds.num_frames == 3 * 125
    f = ds.meta.features
    assert f["observation.state"]["shape"] == (29,) and f["observation.environment_state"]["shape"] == (10,)
    assert f["observation.images.front"]["dtype"] == "video" and f["observation.images.wrist"]["shape"] == (32, 32, 3)
    assert f["action"]["shape"] == (8,) and f["next.success"]["dtype"] == "bool"
    assert "reward_lift" in f["next.info"]["names"] and f["sim.qpos"]["dtype"] == "float32"
    item = ds[200]
    assert tuple(item["observation.images.front"].shape) == (3, 32, 32)
    assert item["task"] == "Grasp the red cube and lift it."
    # the last frame of each episode is the done one; success is latched
    last = ds[124]
    assert bool(last["next.done"]) and bool(last["next.success"]) and not bool(ds[0]["next.done"])
    table = load_episode_table(root)
    assert table["seed"].tolist() == [0, 1, 2]
    assert table["curriculum_level"].tolist() == [1, 1, 1] and table["success"].all()
    side = json.loads((root / SIDECAR).read_text())
    assert side["env"]["type"] == "grasp_cube" and side["committed_episodes"] == 3
    card = (root / "README.md").read_text()
    assert "success rate 100.0%" in card and "policy.type=grasp_expert" in card
    assert not (root / "images").exists() and not (root.parent / ".cams.staging").exists()


def test_recorded_qpos_reproduces_observations(camera_dataset):
    """sim.qpos (what the replay places bodies from) is the state the observation was taken in."""
    import mujoco

    from lerobot_grasp.envs.scene import build_model
    from lerobot_grasp.envs.tasks.grasp_cube import GraspCubeConfig, GraspCubeTask

    root, _ = camera_dataset
    ds = load(root)
    model = build_model(GraspCubeTask(GraspCubeConfig()).scene)
    data = mujoco.MjData(model)
    for idx in (0, 60, 250):
        item = ds[idx]
        data.qpos[:] = item["sim.qpos"].numpy()
        mujoco.mj_kinematics(model, data)
        cube = data.body("cube").xpos
        np.testing.assert_allclose(cube, item["observation.environment_state"][:3].numpy(), atol=1e-5)


def test_existing_root_without_resume_is_refused_untouched(camera_dataset):
    root, _ = camera_dataset
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*")}
    with pytest.raises(FileExistsError, match="--resume=true"):
        record_in_process(root, n=1, num_envs=1, cameras=True)
    assert {p: p.stat().st_mtime_ns for p in root.rglob("*")} == before


def test_resume_with_other_features_is_refused(camera_dataset):
    root, _ = camera_dataset
    with pytest.raises(ValueError, match="features differ"):
        record_in_process(root, n=5, num_envs=1, cameras=False, resume=True)
    assert load(root).num_episodes == 3


def test_check_frame_names_the_bad_feature():
    from lerobot_grasp.datasets.features import check_frame

    feats = {"action": {"dtype": "float32", "shape": (8,)}, "observation.images.front": {"dtype": "video", "shape": (4, 4, 3)}}
    good = {"action": np.zeros(8, np.float32), "observation.images.front": np.zeros((4, 4, 3), np.uint8), "task": "t"}
    check_frame(good, feats)
    with pytest.raises(ValueError, match=r"'action': expected shape \(8,\), got \(7,\)"):
        check_frame({**good, "action": np.zeros(7, np.float32)}, feats)
    with pytest.raises(ValueError, match="'action': expected dtype float32, got float64"):
        check_frame({**good, "action": np.zeros(8)}, feats)
    with pytest.raises(ValueError, match="uint8 image of shape"):
        check_frame({**good, "observation.images.front": np.zeros((4, 4, 3), np.float32)}, feats)
    with pytest.raises(ValueError, match=r"missing \['action'\]"):
        check_frame({"observation.images.front": good["observation.images.front"]}, feats)
    with pytest.raises(ValueError, match="NaN"):
        check_frame({**good, "action": np.full(8, np.nan, np.float32)}, feats)


def test_policy_env_mismatch_is_a_clear_error(tmp_path):
    from lerobot.configs.policies import PreTrainedConfig

    from lerobot_grasp.envs.configs import GraspCubeEnv
    from lerobot_grasp.scripts.record import DatasetRecordConfig, RecordConfig, record

    policy = PreTrainedConfig.from_pretrained(str(REPO / "policies" / "grasp_cube_ppo"))
    policy.pretrained_path = REPO / "policies" / "grasp_cube_ppo"
    root = tmp_path / "ds"
    cfg = RecordConfig(env=GraspCubeEnv(action_mode="joint_pos"), policy=policy,
                       dataset=DatasetRecordConfig(repo_id="test/rec", root=root), num_episodes=1, progress_bar=False)
    with pytest.raises(ValueError) as err:
        record(cfg)
    msg = str(err.value)
    assert "does not match the env" in msg and "action: policy (5,) vs env (8,)" in msg and "--env.action_mode" in msg
    assert not root.exists() and not (tmp_path / ".ds.staging").exists()


def test_sigkill_leaves_loadable_dataset_and_resume_completes(tmp_path):
    from lerobot_grasp.datasets.recorder import load_episode_table

    root = tmp_path / "killed"
    args = ["--policy.type=grasp_expert", "--env.type=grasp_cube", "--num_episodes=40", "--num_envs=2",
            "--dataset.repo_id=test/rec", f"--dataset.root={root}", "--progress_bar=false"]
    proc = subprocess.Popen([str(BIN / "lerobot-grasp-record"), *args], cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, env=dict(os.environ, MUJOCO_GL="egl"))
    info = root / "meta" / "info.json"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if info.exists() and json.loads(info.read_text())["total_episodes"] >= 4:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
    time.sleep(0.3)  # land somewhere inside the next round (rollout, write or commit)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    ds = load(root)
    n = ds.num_episodes
    assert 4 <= n < 40 and n % 2 == 0  # whole rounds only
    assert ds.num_frames == 125 * n
    assert ds[ds.num_frames - 1]["episode_index"].item() == n - 1
    # resume finishes the recording; seeds continue where the committed episodes stop, and the
    # committed files (hard-linked into each new version) are never rewritten
    import hashlib

    committed = {p: hashlib.sha256(p.read_bytes()).hexdigest()
                 for p in [*(root / "data").rglob("*.parquet"), *(root / "meta" / "episodes").rglob("*.parquet")]}
    done = run_cli("--resume=true", *[a.replace("--num_episodes=40", f"--num_episodes={n + 2}") for a in args])
    assert done.returncode == 0, done.stderr[-3000:]
    ds = load(root)
    assert ds.num_episodes == n + 2 and ds.num_frames == 125 * (n + 2)
    table = load_episode_table(root)
    assert table["seed"].tolist() == list(range(n + 2))
    assert table["dataset_from_index"].tolist() == [125 * i for i in range(n + 2)]
    assert table["success"].all()
    assert {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in committed} == committed


def test_staging_swap_and_recover_of_a_commit_cut_between_its_two_renames(tmp_path, monkeypatch):
    """The non-atomic fallback (no renameat2): a crash after ``root -> .previous`` is repaired on restart."""
    from lerobot_grasp.datasets import staging

    root = tmp_path / "ds"
    stage, previous, _ = staging.sibling_paths(root)
    (root / "data").mkdir(parents=True)
    (root / "data" / "a.parquet").write_text("v1")
    (root / "meta.json").write_text("v1")
    staging.fork(root, stage)
    assert os.stat(stage / "data" / "a.parquet").st_ino == os.stat(root / "data" / "a.parquet").st_ino  # hard link
    assert os.stat(stage / "meta.json").st_ino != os.stat(root / "meta.json").st_ino  # copy
    (stage / "meta.json").write_text("v2")
    assert (root / "meta.json").read_text() == "v1"
    monkeypatch.setattr(staging, "_renameat2_exchange", lambda a, b: False)
    staging.swap_in(stage, root)
    assert (root / "meta.json").read_text() == "v2" and not stage.exists() and not previous.exists()

    os.rename(root, previous)  # the fallback's first rename, then a crash
    stage.mkdir()
    staging.recover(root)
    assert (root / "meta.json").read_text() == "v2" and not stage.exists() and not previous.exists()
    with staging.RootLock(root), pytest.raises(RuntimeError, match="another recorder"):
        with staging.RootLock(root):
            pass
