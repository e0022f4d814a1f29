"""MCAP -> LeRobotDataset with the sim's feature names and values; the LeRobot Robot over DDS."""

import os
import random
import time
from pathlib import Path

import numpy as np
import pytest

from deploy_helpers import joint_pos_rollout, make_env
from lerobot_grasp.deploy.config import AdapterConfig, AdapterError
from lerobot_grasp.deploy.convert import ConvertOptions, convert

ROOT = Path(__file__).resolve().parents[1]


def test_convert_recording_matches_sim_observations(tmp_path):
    cfg = AdapterConfig()
    from lerobot_grasp.deploy.mcap_io import RosMcapWriter

    both = tmp_path / "both.mcap"
    with RosMcapWriter(both) as w:  # two episodes, 10 s apart, in one recording
        obs1, act1 = joint_pos_rollout(w, cfg, steps=20, seed=3)
        obs2, act2 = joint_pos_rollout(w, cfg, steps=15, seed=4, t0=1_700_000_010_000_000_000)
    info = convert(both, cfg, "local/test_real", tmp_path / "ds", ConvertOptions(fps=25))
    assert info["episodes"] == 2 and info["frames"] == 35

    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/test_real", root=tmp_path / "ds")
    assert ds.meta.features["observation.state"]["shape"] == (29,)
    assert ds.meta.features["observation.environment_state"]["shape"] == (10,)
    assert ds.meta.features["action"]["shape"] == (8,)
    assert ds.num_episodes == 2 and len(ds) == 35
    want_obs = obs1 + obs2
    want_act = np.concatenate([act1, act2])
    for i in (0, 1, 10, 19, 20, 34):
        item = ds[i]
        np.testing.assert_allclose(item["observation.state"].numpy(), want_obs[i]["agent_pos"], atol=2e-6, rtol=1e-6)
        np.testing.assert_allclose(item["observation.environment_state"].numpy(), want_obs[i]["environment_state"], atol=2e-6, rtol=1e-6)
        np.testing.assert_allclose(item["action"].numpy(), np.clip(want_act[i], -1, 1), atol=2e-6)
    assert bool(ds[19]["next.done"]) and not bool(ds[18]["next.done"]) and bool(ds[34]["next.done"])
    with pytest.raises(FileExistsError):
        convert(both, cfg, "local/test_real", tmp_path / "ds", ConvertOptions())
    no_cmds = AdapterConfig.from_dict({"commands": {"arm": {"topic": "/other", "type": "trajectory_msgs/msg/JointTrajectory"}}})
    with pytest.raises(AdapterError, match="arm command topic /other"):
        convert(both, no_cmds, "local/x", tmp_path / "ds2", ConvertOptions())
    assert not (tmp_path / "ds2").exists()


def test_lerobot_robot_over_dds(tmp_path):
    """make_robot_from_config(--robot.type=panda_ros2) against a robot publishing on loopback DDS."""
    import lerobot_grasp.plugin  # noqa: F401
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from lerobot.robots.utils import make_robot_from_config
    from lerobot.utils.feature_utils import hw_to_dataset_features

    from lerobot_grasp.deploy.bridge import sim_state_messages
    from lerobot_grasp.deploy.commands import parse_positions
    from lerobot_grasp.deploy.config_robot import PandaRos2Config
    from lerobot_grasp.deploy.sources import LOOPBACK_URI, dds_topic, participant, ros_qos
    from lerobot_grasp.envs.scene import JOINT_LOWER, JOINT_UPPER

    os.environ.setdefault("CYCLONEDDS_URI", LOOPBACK_URI)
    os.environ["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() + 7).randint(120, 220))
    try:
        cfg = AdapterConfig()
        dp = participant(loopback=True)
        writers = {tc.topic: DataWriter(dp, dds_topic(dp, tc.topic, tc.type), qos=ros_qos(tc.qos)) for tc in (cfg.joint_states, cfg.object_pose)}
        cmd_reader = DataReader(dp, dds_topic(dp, cfg.commands.arm.topic, cfg.commands.arm.type), qos=ros_qos("default"))
        env = make_env("joint_pos")
        obs, _ = env.reset(seed=[6])

        import threading

        stop = threading.Event()

        def publish():  # the "robot": 100 Hz joint states and poses
            while not stop.is_set():
                for topic, _r, m in sim_state_messages(env, cfg, time.time_ns()):
                    writers[topic].write(m)
                time.sleep(0.01)

        th = threading.Thread(target=publish, daemon=True)
        th.start()
        robot = make_robot_from_config(PandaRos2Config(adapter_config=str(ROOT / "configs" / "deploy_panda_ros2.yaml"),
                                                       loopback=True, calibration_dir=tmp_path / "calib"))
        assert type(robot).__name__ == "PandaRos2"
        feats = hw_to_dataset_features(robot.observation_features, "observation")
        assert feats["observation.state"]["shape"] == (39,)
        assert hw_to_dataset_features(robot.action_features, "action")["action"]["shape"] == (8,)
        robot.connect()
        o = robot.get_observation()
        got = np.array([o[k] for k in robot.observation_features])
        np.testing.assert_allclose(got[:29], obs["agent_pos"][0], atol=1e-9)
        np.testing.assert_allclose(got[29:], obs["environment_state"][0], atol=1e-9)
        far = {f"joint{i}.pos": 10.0 for i in range(1, 8)} | {"gripper.pos": 1.0}
        sent = robot.send_action(far)  # an absurd target: the safety layer limits it
        arm = np.array([sent[f"joint{i}.pos"] for i in range(1, 8)])
        assert np.all(arm <= JOINT_UPPER) and np.all(arm >= JOINT_LOWER) and sent["gripper.pos"] == 0.04
        assert np.all(np.abs(arm - obs["agent_pos"][0, :7]) <= 2.61 / 25 + 1e-9)
        deadline = time.monotonic() + 5
        msgs = []
        while not msgs and time.monotonic() < deadline:
            msgs = cmd_reader.take(N=10)
            time.sleep(0.01)
        np.testing.assert_allclose(parse_positions(msgs[-1], cfg.robot.joint_names), arm)
        robot.disconnect()
        stop.set()
        th.join()
        env.close()
    finally:
        os.environ.pop("ROS_DOMAIN_ID", None)


def test_convert_with_a_camera(tmp_path):
    cfg = AdapterConfig.from_dict({"cameras": {"front": {"topic": "/camera/front/image_raw/compressed",
                                                         "type": "sensor_msgs/msg/CompressedImage"}}})
    rec = tmp_path / "cam.mcap"
    obs, _ = joint_pos_rollout(rec, cfg, steps=8, seed=5, camera_size=(64, 64))
    info = convert(rec, cfg, "local/test_cam", tmp_path / "ds", ConvertOptions(image_size=(64, 64)))
    assert info["frames"] == 8
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("local/test_cam", root=tmp_path / "ds")
    assert ds.meta.features["observation.images.front"]["dtype"] == "video"
    img = ds[3]["observation.images.front"].numpy()  # (3, H, W) float in [0, 1]
    assert img.shape == (3, 64, 64)
    diff = np.abs(img.transpose(1, 2, 0) * 255 - obs[3]["front"].astype(float)).mean()
    assert diff < 12  # JPEG + video coding, same picture


def test_image_decoding_and_rclpy_missing():
    import cv2

    from lerobot_grasp.deploy.images import decode_image
    from lerobot_grasp.deploy.ros2_types import CompressedImage, Image
    from lerobot_grasp.deploy.sources import RclpySource

    rgb = np.random.default_rng(0).integers(0, 255, (6, 8, 3), dtype=np.uint8)
    raw = Image(height=6, width=8, encoding="bgr8", step=8 * 3 + 4,
                data=np.pad(rgb[..., ::-1], ((0, 0), (0, 4 // 3 + 1), (0, 0)))[:, :, :].reshape(6, -1)[:, : 8 * 3 + 4].tobytes())
    np.testing.assert_array_equal(decode_image(raw), rgb)
    ok, png = cv2.imencode(".png", rgb[..., ::-1])
    np.testing.assert_array_equal(decode_image(CompressedImage(format="png", data=png.tobytes())), rgb)
    with pytest.raises(AdapterError, match="could not be decoded"):
        decode_image(CompressedImage(format="jpeg", data=b"\x00\x01garbage"), topic="/cam")
    with pytest.raises(AdapterError, match="encoding '16UC1' not supported"):
        decode_image(Image(height=1, width=1, encoding="16UC1", step=2, data=b"\x00\x00"))
    try:
        import rclpy  # noqa: F401
    except ImportError:
        with pytest.raises(RuntimeError, match="sourced ROS 2 install"):
            RclpySource(AdapterConfig())
