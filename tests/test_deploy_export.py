"""Export: TorchScript and ONNX equal the PyTorch policy (<= 1e-5) on real env observations."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from lerobot_grasp.deploy.export import ExportedPolicy, export_policy, load_policy, reference_action
from deploy_helpers import make_env

POLICY = Path(__file__).resolve().parents[1] / "policies" / "grasp_cube_ppo"


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "exp"
    export_policy(POLICY, out)
    return out


def test_parity_on_env_rollout(export_dir):
    policy, _ = load_policy(POLICY)
    backends = {b: ExportedPolicy(export_dir, b) for b in ("torchscript", "onnx")}
    env = make_env()
    obs, _ = env.reset(seed=[11])
    states, envs = [], []
    for _ in range(60):
        states.append(obs["agent_pos"][0].astype(np.float32))
        envs.append(obs["environment_state"][0].astype(np.float32))
        a = reference_action(policy, [states[-1][None], envs[-1][None]])
        obs, *_ = env.step(a)
    env.close()
    s, e = np.array(states), np.array(envs)
    ref = reference_action(policy, [s, e])
    for name, exp in backends.items():
        assert np.abs(exp(s, e) - ref).max() <= 1e-5, name
        assert np.abs(exp(s[7], e[7]) - ref[7]).max() <= 1e-5, name  # unbatched call
    meta = json.loads((export_dir / "export.json").read_text())
    assert meta["action_mode"] == "ee_delta_pos_yaw" and meta["control_freq"] == 25
    assert [i["shape"] for i in meta["inputs"]] == [[26], [10]]


def test_tampered_export_is_refused(export_dir, tmp_path):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(export_dir, bad)
    data = bytearray((bad / "policy.onnx").read_bytes())
    data[-10] ^= 0xFF
    (bad / "policy.onnx").write_bytes(bytes(data))
    with pytest.raises(ValueError, match="SHA-256"):
        ExportedPolicy(bad, "onnx")
    with pytest.raises(FileNotFoundError, match="export.json"):
        ExportedPolicy(tmp_path, "onnx")


def test_export_cli_and_wrong_policy_type(tmp_path, monkeypatch, capsys):
    from lerobot_grasp.scripts import export as cli

    out = tmp_path / "cli"
    monkeypatch.setattr(sys, "argv", ["lerobot-grasp-export", f"--policy.path={POLICY}", f"--output_dir={out}", "--formats=[onnx]"])
    cli.main()
    stdout = capsys.readouterr().out
    report = json.loads(stdout[stdout.index("{"):])
    assert report["parity_max_abs_diff"]["onnx"] <= 1e-5
    assert (out / "policy.onnx").is_file() and not (out / "policy.pt").exists()
    (tmp_path / "expert").mkdir()
    (tmp_path / "expert" / "config.json").write_text(json.dumps({"type": "grasp_expert"}))
    with pytest.raises(ValueError, match="only 'grasp_ppo'"):
        export_policy(tmp_path / "expert", tmp_path / "x")
    assert not (tmp_path / "x").exists()


VISION = Path(__file__).resolve().parents[1] / "policies" / "grasp_cube_vision"


def test_camera_student_exports_with_its_cnn_and_matches_on_rendered_frames(tmp_path):
    """The shipped grasp_vision student: uint8 camera frames + state in, ONNX/TorchScript = PyTorch."""
    from lerobot_grasp.deploy.export import vision_reference_action
    from lerobot_grasp.envs.configs import GraspCubeEnv

    meta = export_policy(VISION, tmp_path / "v")
    assert meta["policy_type"] == "grasp_vision"
    assert [(i["name"], i["shape"], i["dtype"]) for i in meta["inputs"]] == [
        ("observation.images.front", [64, 64, 3], "uint8"), ("observation.images.wrist", [64, 64, 3], "uint8"),
        ("observation.state", [26], "float32")]
    policy, _ = load_policy(VISION)
    env = GraspCubeEnv(obs_type="pixels", image_size=64, action_mode="ee_delta_pos_yaw", curriculum_level=3,
                       visual_randomization="train").make_batched(4, num_threads=1)
    obs, _ = env.reset(seed=5)
    frames = []
    for _ in range(8):
        frames.append([obs["pixels"]["front"].copy(), obs["pixels"]["wrist"].copy(), obs["agent_pos"].astype(np.float32)])
        obs, *_ = env.step(vision_reference_action(policy, frames[-1]))
    env.close()
    inputs = [np.concatenate(parts) for parts in zip(*frames)]
    ref = vision_reference_action(policy, inputs)
    for backend in ("torchscript", "onnx"):
        exp = ExportedPolicy(tmp_path / "v", backend)
        assert np.abs(exp(*inputs) - ref).max() <= 1e-5, backend
        assert np.abs(exp(*(x[3] for x in inputs)) - ref[3]).max() <= 1e-5, backend  # one frame
        with pytest.raises(ValueError, match="observation.images.front: expected shape"):
            exp(inputs[0][:, :32], inputs[1], inputs[2])
