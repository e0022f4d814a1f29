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
    for e in np.unique(ep):
        assert (np.diff(ks[ep == e]) == 1).all()
