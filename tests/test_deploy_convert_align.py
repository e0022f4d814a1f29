"""The converter on recordings from other writers: frame-exact pairing under stamp jitter, gaps
reported, NaN samples skipped, one-line CLI errors, the sim recorder's names."""

import numpy as np
import pytest

from deploy_helpers import jittered_recording
from lerobot_grasp.deploy.config import AdapterConfig
from lerobot_grasp.deploy.convert import ConvertOptions, convert
from lerobot_grasp.envs.robot import unnormalize_joint_pos

Q0 = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.8])


def _steps(root, repo="local/jit"):
    """Per frame: (step of the state, step of the action) -- decoded from q = Q0 + 1e-4 k, target = q + 0.01."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(repo, root=root)
    st = np.stack([np.asarray(x) for x in ds.hf_dataset["observation.state"]])[:, :7]
    act = np.stack([np.asarray(x) for x in ds.hf_dataset["action"]])[:, :7]
    ks = np.round((st - Q0).mean(1) / 1e-4).astype(int)
    ka = np.round((unnormalize_joint_pos(act) - 0.01 - Q0).mean(1) / 1e-4).astype(int)
    return ds, ks, ka


@pytest.mark.parametrize("hz", [50, 30])
def test_jittered_recording_pairs_each_state_with_its_own_command(tmp_path, hz):
    cfg = AdapterConfig()
    n = jittered_recording(tmp_path / "jit.mcap", cfg, hz=hz, seconds=5.0, jitter_s=0.001)
    info = convert(tmp_path / "jit.mcap", cfg, "local/jit", tmp_path / "ds", ConvertOptions(fps=hz))
    ds, ks, ka = _steps(tmp_path / "ds")
    assert len(ds) == info["frames"] == n and info["episodes"] == 1
    assert (ks == np.arange(n)).all()  # every control step is a frame, in order
    assert (ka == ks).all(), f"{(ka == ks).sum()} of {n} frames pair a state with its own action"


def test_gap_is_reported_not_misaligned(tmp_path):
    cfg = AdapterConfig()
    n = jittered_recording(tmp_path / "gap.mcap", cfg, hz=50, seconds=4.0, gap=(100, 105))  # 100 ms lost
    info = convert(tmp_path / "gap.mcap", cfg, "local/jit", tmp_path / "ds", ConvertOptions(fps=50))
    ds, ks, ka = _steps(tmp_path / "ds")
    assert (ka == ks).all()
    assert info["frames"] == n - 5
    assert info["missing_frames"] == 5 and len(info["gaps"]) == 1
    # no episode spans the gap: each episode's frames are consecutive control steps
    ep = np.asarray(ds.hf_dataset["episode_index"])
    done = np.asarray(ds.hf_dataset["next.done"]).reshape(-1)
    for e in np.unique(ep):
        assert (np.diff(ks[ep == e]) == 1).all()
        assert done[ep == e][-1] and not done[ep == e][:-1].any()  # the frame before the gap ends its episode


def _cli(monkeypatch, *args):
    """``lerobot-grasp-convert`` in this process (a new interpreter costs ~10 s): its exit message."""
    import sys

    from lerobot_grasp.scripts import convert as script

    monkeypatch.setattr(sys, "argv", ["lerobot-grasp-convert", *args])
    with pytest.raises(SystemExit) as exc:
        script.main()
    return str(exc.value.code)


def test_cli_errors_are_one_line(tmp_path, monkeypatch):
    from rosbags.rosbag2 import Writer

    from lerobot_grasp.deploy.ros2_types import Header, JointState, ns_to_stamp, typestore

    cfg = AdapterConfig()
    good = tmp_path / "good.mcap"
    jittered_recording(good, cfg, seconds=2.0)
    data = good.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    (tmp_path / "empty.mcap").write_bytes(b"")
    with Writer(tmp_path / "bag", version=9) as w:
        c = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=typestore())
        w.write(c, 1, JointState(header=Header(stamp=ns_to_stamp(1)), name=["a"], position=[0.0], velocity=[0.0], effort=[]).serialize())
    (tmp_path / "db3.mcap").write_bytes(next((tmp_path / "bag").glob("*.db3")).read_bytes())
    other = AdapterConfig.from_dict({"robot": {"joint_names": [f"panda_joint{i}" if i != 4 else "joint_4" for i in range(1, 8)]}})
    jittered_recording(tmp_path / "noj4.mcap", other, seconds=1.0)
    conf = "configs/deploy_panda_ros2.yaml"
    cases = {
        "cut.mcap": (["--strict=true"], "strict mode"),
        "empty.mcap": ([], "is empty"),
        "db3.mcap": ([], "rosbag2 SQLite (.db3) file"),
        "noj4.mcap": ([], "['panda_joint4'] not in the message"),
    }
    import os

    monkeypatch.chdir(os.path.dirname(os.path.dirname(__file__)))
    for name, (extra, want) in cases.items():
        root = tmp_path / f"ds_{name}"
        msg = _cli(monkeypatch, f"--input={tmp_path / name}", f"--adapter.config={conf}", f"--root={root}", "--fps=50", *extra)
        assert msg.startswith("lerobot-grasp-convert: error: ") and "\n" not in msg and want in msg, (name, msg)
        assert str(tmp_path / name) in msg, msg  # names the file
        assert not root.exists() and not any(tmp_path.glob(f".ds_{name}*")), name  # nothing half-written
    # and the installed command itself: one line on stderr, no traceback, non-zero exit
    from cli_helpers import run

    proc = run("lerobot-grasp-convert", f"--input={tmp_path / 'db3.mcap'}", f"--adapter.config={conf}", f"--root={tmp_path / 'p'}")
    err = [line for line in proc.stderr.splitlines() if "error" in line.lower() or "Traceback" in line]
    assert proc.returncode != 0 and "Traceback" not in proc.stderr and len(err) == 1 and "rename it to .db3" in err[0], proc.stderr


def test_nan_sample_is_skipped_and_counted(tmp_path):
    cfg = AdapterConfig()
    n = jittered_recording(tmp_path / "nan.mcap", cfg, hz=50, seconds=2.0, nan_at=(40,))
    info = convert(tmp_path / "nan.mcap", cfg, "local/jit", tmp_path / "ds", ConvertOptions(fps=50))
    assert info["nan_samples_skipped"] == {"/joint_states": 1}
    ds, ks, ka = _steps(tmp_path / "ds")
    assert (ka == ks).all() and 40 not in ks and len(ds) == n - 1
    assert info["missing_frames"] == 1


def test_converted_dataset_on_disk_has_the_sim_recorders_names_and_robot_type(tmp_path):
    """Through LeRobotDataset's meta: the converted dataset against the shipped sim recording
    (datasets/grasp_cube_expert_state, recorded by the sim recorder in joint_pos mode)."""
    from pathlib import Path

    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    from lerobot_grasp.datasets.features import dataset_features as recorder_features
    from lerobot_grasp.deploy.convert import dataset_features
    from lerobot_grasp.envs.configs import GraspCubeEnv
    from lerobot_grasp.envs.names import ROBOT_TYPE

    cfg = AdapterConfig()
    jittered_recording(tmp_path / "r.mcap", cfg, seconds=1.0)
    convert(tmp_path / "r.mcap", cfg, "local/names", tmp_path / "ds", ConvertOptions(fps=50))
    conv = LeRobotDataset("local/names", root=tmp_path / "ds").meta
    sim = LeRobotDatasetMetadata("local/sample", root=Path(__file__).resolve().parents[1] / "datasets/grasp_cube_expert_state")
    assert conv.robot_type == sim.robot_type == ROBOT_TYPE
    assert not hasattr(ConvertOptions(), "robot_type")  # not an option: the contract's, always
    for key in ("observation.state", "observation.environment_state", "action", "next.done"):
        for attr in ("names", "shape", "dtype"):
            assert conv.features[key][attr] == sim.features[key][attr], (key, attr)
    # every action mode: the converter's features are the sim recorder's
    for mode in ("joint_pos", "joint_vel", "ee_delta", "ee_delta_pos", "ee_delta_pos_yaw"):
        env = GraspCubeEnv(action_mode=mode).make_batched(1, num_threads=1)
        try:
            rec = recorder_features(env, [], use_videos=False)
        finally:
            env.close()
        ours = dataset_features(cfg, ConvertOptions(action_mode=mode))
        for key in ("observation.state", "observation.environment_state", "action"):
            assert ours[key] == rec[key], (mode, key)
