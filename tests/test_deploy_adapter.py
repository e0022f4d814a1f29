"""Adapter: sim state -> ROS 2 messages in real recordings -> adapter -> the env's observation."""

import math

import numpy as np
import pytest

from deploy_helpers import DT, T0, make_env
from lerobot_grasp.deploy.adapter import ObservationAdapter
from lerobot_grasp.deploy.config import AdapterConfig, AdapterError, ClockJumpError
from lerobot_grasp.deploy.bridge import sim_state_messages
from lerobot_grasp.deploy.export import load_policy, reference_action
from lerobot_grasp.deploy.mcap_io import RecordingError, RosMcapWriter, iter_mcap
from lerobot_grasp.deploy.ros2_types import (
    Header, JointState, PoseStamped, TFMessage, Transform, TransformStamped, Vector3, ns_to_stamp,
)
from lerobot_grasp.deploy.sources import RecordingSource, check_recording_topics

from test_deploy_export import POLICY


def _rollout(steps=40, seed=5):
    """PPO rollout at level 3: per step the env observation, the action and the sim messages."""
    policy, _ = load_policy(POLICY)
    env = make_env()
    obs, _ = env.reset(seed=[seed])
    cfg = AdapterConfig()
    out = []
    for k in range(steps):
        t = T0 + k * DT
        o = {key: v[0].copy() for key, v in obs.items()}
        a = reference_action(policy, [obs["agent_pos"].astype(np.float32), obs["environment_state"].astype(np.float32)])
        out.append((t, o, a[0], sim_state_messages(env, cfg, t), env))
        obs, *_ = env.step(a)
    return out, env


@pytest.fixture(scope="module")
def rollout():
    data, env = _rollout()
    yield data
    env.close()


def _replay_and_compare(messages_iter, cfg, rollout, tol=1e-9):
    ad = ObservationAdapter(cfg, "ee_delta_pos_yaw")
    n = 0
    for topic, msg, t in messages_iter:
        ad.push(topic, msg, t)
        if topic != cfg.joint_states.topic:  # the trigger, published after the pose
            continue
        k = (t - T0) // DT
        ad.kin.controller.last_action[0] = rollout[k - 1][2] if k > 0 else np.array([0, 0, 0, 0, 1.0])
        o = ad.observation()
        assert o is not None
        np.testing.assert_allclose(o.state, rollout[k][1]["agent_pos"], atol=tol, rtol=0)
        np.testing.assert_allclose(o.env_state, rollout[k][1]["environment_state"], atol=tol, rtol=0)
        n += 1
    ad.close()
    return n


def test_parity_through_mcap(rollout, tmp_path):
    cfg = AdapterConfig()
    path = tmp_path / "sim.mcap"
    with RosMcapWriter(path) as w:
        for t, _o, _a, msgs, _e in rollout:
            for topic, rtype, m in msgs:
                w.write(topic, rtype, m, t)
    src = RecordingSource(path)
    check_recording_topics(cfg, src.topic_types())
    assert _replay_and_compare(src.messages(), cfg, rollout) == len(rollout)
    assert not src.report.damaged


def test_parity_through_db3_bag(rollout, tmp_path):
    from rosbags.rosbag2 import Writer

    from lerobot_grasp.deploy.ros2_types import typestore

    cfg = AdapterConfig()
    bag = tmp_path / "bag"
    with Writer(bag, version=9) as w:
        conns = {}
        for t, _o, _a, msgs, _e in rollout:
            for topic, rtype, m in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, rtype, typestore=typestore())
                w.write(conns[topic], t, m.serialize())
    assert _replay_and_compare(RecordingSource(bag).messages(), cfg, rollout) == len(rollout)


def test_units_tf_and_static_transform(rollout):
    """Degrees, millimetres, and the cube pose from /tf in a camera frame with a static transform."""
    cam = [0.3, -0.2, 0.9, math.cos(0.35), 0.0, 0.0, math.sin(0.35)]  # camera pose in the base frame
    cfg = AdapterConfig.from_dict({
        "units": {"angle": "deg", "length": "mm"},
        "object_pose": {"topic": "/tf", "type": "tf2_msgs/msg/TFMessage"}, "tf_parent": "camera", "tf_child": "cube",
        "static_transforms": {"camera": cam},
    })
    import mujoco

    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, np.array(cam[3:]))
    R = R.reshape(3, 3)

    def msgs():
        for t, _o, _a, sim_msgs, _e in rollout:
            pose = sim_msgs[0][2].pose
            js = sim_msgs[1][2]
            js = JointState(header=js.header, name=js.name,
                            position=[v * (180 / math.pi) if i < 7 else v * 1000 for i, v in enumerate(js.position)],
                            velocity=[v * (180 / math.pi) if i < 7 else v * 1000 for i, v in enumerate(js.velocity)])
            q_obj = np.array([pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z])
            p_cam = R.T @ (np.array([pose.position.x, pose.position.y, pose.position.z]) - np.array(cam[:3]))
            q_cam = np.zeros(4)
            mujoco.mju_mulQuat(q_cam, np.array([cam[3], -cam[4], -cam[5], -cam[6]]), q_obj)
            tf = TFMessage(transforms=[
                TransformStamped(header=Header(stamp=ns_to_stamp(t), frame_id="world"), child_frame_id="other"),
                TransformStamped(header=Header(stamp=ns_to_stamp(t), frame_id="camera"), child_frame_id="cube",
                                 transform=Transform(Vector3(*(p_cam * 1000)), _quat(q_cam))),
            ])
            yield "/tf", tf, t
            yield "/joint_states", js, t
    assert _replay_and_compare(msgs(), cfg, rollout, tol=1e-9) == len(rollout)


def _quat(q):
    from lerobot_grasp.deploy.ros2_types import Quaternion

    return Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))


def _sim_msgs(rollout, k=0):
    return {topic: m for topic, _r, m in rollout[k][3]}


def test_bad_joint_names_nan_and_ranges(rollout):
    msgs = _sim_msgs(rollout)
    cfg = AdapterConfig.from_dict({"robot": {"joint_names": [f"fr3_joint{i}" for i in range(1, 8)]}})
    ad = ObservationAdapter(cfg, "ee_delta_pos_yaw")
    ad.push("/joint_states", msgs["/joint_states"], T0)
    ad.push("/cube_pose", msgs["/cube_pose"], T0)
    with pytest.raises(AdapterError, match=r"fr3_joint1.*not in the message.*panda_joint1"):
        ad.observation()
    ad = ObservationAdapter(AdapterConfig(), "ee_delta_pos_yaw")
    js = msgs["/joint_states"]
    pos = list(js.position)
    pos[3] = float("nan")
    ad.push("/joint_states", JointState(header=js.header, name=js.name, position=pos, velocity=js.velocity), T0)
    ad.push("/cube_pose", msgs["/cube_pose"], T0)
    with pytest.raises(AdapterError, match=r"position of \['panda_joint4'\] is NaN"):
        ad.observation()
    pos = [v * 57.3 if i < 7 else v for i, v in enumerate(js.position)]  # degrees sent, radians configured
    ad.push("/joint_states", JointState(header=Header(stamp=ns_to_stamp(T0 + 1)), name=js.name, position=pos, velocity=js.velocity), T0)
    with pytest.raises(AdapterError, match="outside the Panda's limits: wrong units"):
        ad.observation()
    p = msgs["/cube_pose"]
    bad = PoseStamped(header=Header(stamp=p.header.stamp, frame_id="camera_optical"), pose=p.pose)
    ad = ObservationAdapter(AdapterConfig(), "ee_delta_pos_yaw")
    ad.push("/joint_states", js, T0)
    ad.push("/cube_pose", bad, T0)
    with pytest.raises(AdapterError, match="static_transforms.camera_optical"):
        ad.observation()


def test_staleness_sync_and_clock_jumps(rollout):
    msgs = _sim_msgs(rollout)
    cfg = AdapterConfig()
    ad = ObservationAdapter(cfg, "ee_delta_pos_yaw")
    js, pose = msgs["/joint_states"], msgs["/cube_pose"]

    def at(msg, t):
        msg = type(msg)(**{f: getattr(msg, f) for f in msg.__dataclass_fields__})
        msg.header = Header(stamp=ns_to_stamp(t), frame_id=msg.header.frame_id)
        return msg

    ad.push("/cube_pose", at(pose, T0), T0)
    ad.push("/joint_states", at(js, T0 + 150_000_000), T0)  # pose 150 ms old, max_age 0.2 s: held
    assert ad.observation() is not None
    ad.push("/joint_states", at(js, T0 + 250_000_000), T0)  # 250 ms: stale
    assert ad.observation() is None
    assert ad.stale_topics() == ["/cube_pose"]
    assert set(ad.stale_topics(now_ns=T0 + 2_000_000_000)) == {"/joint_states", "/cube_pose"}
    ad.push("/cube_pose", at(pose, T0 + 260_000_000), T0)  # within the slop after the joint state
    assert ad.observation() is not None
    with pytest.raises(ClockJumpError, match=r"clock jump on /joint_states: stamp went back by 0\.2"):
        ad.push("/joint_states", at(js, T0 + 50_000_000), T0)
    assert ad.observation() is None  # buffers cleared: nothing stale is used
    ad.push("/joint_states", at(js, T0), T0)
    with pytest.raises(ClockJumpError, match="forward"):
        ad.push("/joint_states", at(js, T0 + 10_000_000_000), T0)
    # A zero header stamp falls back to the receive time.
    ad.reset()
    ad.push("/joint_states", at(js, 0), T0 + 5)
    assert ad.latest_trigger().stamp_ns == T0 + 5


def test_config_and_policy_mismatch_errors(tmp_path):
    (tmp_path / "a.yaml").write_text("joint_states: {topic: /joint_states, type: sensor_msgs/msg/JointState, max_agee_s: 1}\n")
    with pytest.raises(AdapterError, match=r"unknown key\(s\) \['max_agee_s'\]"):
        AdapterConfig.from_yaml(tmp_path / "a.yaml")
    with pytest.raises(AdapterError, match="joint_names must be 7"):
        AdapterConfig.from_dict({"robot": {"joint_names": ["a", "b"]}})
    ad = ObservationAdapter(AdapterConfig(), "ee_delta_pos_yaw")
    ad.check_policy({"observation.state": (26,), "observation.environment_state": (10,)}, 5)
    with pytest.raises(AdapterError, match=r"expects shape \(29,\), the adapter builds \(26,\)"):
        ad.check_policy({"observation.state": (29,), "observation.environment_state": (10,)}, 5)
    with pytest.raises(AdapterError, match="observation.images.front"):
        ad.check_policy({"observation.state": (26,), "observation.images.front": (3, 128, 128)}, 5)
    with pytest.raises(AdapterError, match="outputs 8 actions"):
        ad.check_policy({"observation.state": (26,)}, 8)
    ad.check_policy({"observation.state": (26,), "observation.environment_state": (10,)}, 5, "grasp_cube")
    with pytest.raises(AdapterError, match="env.type=stack_blocks; deployment builds GraspCube observations only"):
        ad.check_policy({"observation.state": (26,), "observation.environment_state": (10,)}, 5, "stack_blocks")
    with pytest.raises(AdapterError, match=r"/cube_pose is not in the recording"):
        check_recording_topics(AdapterConfig(), {"/joint_states": "sensor_msgs/msg/JointState"})
    with pytest.raises(AdapterError, match="has type sensor_msgs/msg/String"):
        check_recording_topics(AdapterConfig(), {"/joint_states": "sensor_msgs/msg/String", "/cube_pose": "geometry_msgs/msg/PoseStamped"})


# ----------------------------------------------------------------------------- damaged recordings


@pytest.fixture(scope="module")
def long_recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "long.mcap"
    names = [f"panda_joint{i}" for i in range(1, 8)] + ["panda_finger_joint1", "panda_finger_joint2"]
    rng = np.random.default_rng(0)
    with RosMcapWriter(path) as w:
        for k in range(6000):  # ~1.4 MB of incompressible joint states: several 256 KB chunks
            t = T0 + k * 2_000_000
            w.write("/joint_states", "sensor_msgs/msg/JointState",
                    JointState(header=Header(stamp=ns_to_stamp(t)), name=names, position=rng.normal(size=9).tolist(),
                               velocity=rng.normal(size=9).tolist()), t)
    return path


def test_truncated_mcap_is_salvaged_or_refused(long_recording, tmp_path):
    data = long_recording.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    src = RecordingSource(cut)
    n = sum(1 for _ in src.messages())
    assert 1000 < n < 6000
    assert src.report.truncated and "cut short" in src.report.summary()
    with pytest.raises(RecordingError, match="strict mode"):
        list(RecordingSource(cut, strict=True).messages())


def test_corrupt_chunk_is_skipped(long_recording, tmp_path):
    from mcap.reader import make_reader

    with open(long_recording, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 3
    data = bytearray(long_recording.read_bytes())
    c = chunks[1]
    data[c.chunk_start_offset + c.chunk_length // 2] ^= 0x5A
    bad = tmp_path / "flip.mcap"
    bad.write_bytes(bytes(data))
    src = RecordingSource(bad)
    stamps = [t for _, _, t in src.messages()]
    assert len(src.report.chunks_skipped) == 1 and "chunk 2" in src.report.chunks_skipped[0]
    assert 3000 < len(stamps) < 6000 and stamps == sorted(stamps)
    assert not src.report.truncated


def test_garbage_and_empty_files(tmp_path):
    (tmp_path / "g.mcap").write_bytes(b"this is not a recording" * 10)
    with pytest.raises(RecordingError, match="not an MCAP file"):
        list(iter_mcap(tmp_path / "g.mcap"))
    (tmp_path / "e.mcap").write_bytes(b"")
    with pytest.raises(RecordingError, match="empty"):
        list(iter_mcap(tmp_path / "e.mcap"))
    with pytest.raises(FileNotFoundError):
        RecordingSource(tmp_path / "missing.mcap")


def test_runner_refuses_a_policy_of_another_task():
    """Deployment is GraspCube-only: a StackBlocks policy gets one line saying so, not a shape mismatch."""
    from lerobot_grasp.deploy.runner import DeployRunner, load_deploy_policy

    policy = load_deploy_policy(POLICY.parent / "stack_blocks_ppo")
    assert policy.env_type == "stack_blocks"
    with pytest.raises(AdapterError, match="GraspCube observations only"):
        DeployRunner(policy, AdapterConfig())
    assert load_deploy_policy(POLICY).env_type == "grasp_cube"


def test_recording_tools_refuse_an_adapter_config_without_the_cube_pose(tmp_path):
    """The converter and the panda_ros2 robot write the sim datasets' layout (with the cube pose):
    an adapter config for the camera student (object_pose: null) is refused by name, nothing written."""
    from lerobot_grasp.deploy.config import AdapterConfig, AdapterError
    from lerobot_grasp.deploy.config_robot import PandaRos2Config
    from lerobot_grasp.deploy.convert import ConvertOptions, convert
    from lerobot_grasp.deploy.robot import PandaRos2

    from pathlib import Path

    vision_cfg = Path(__file__).resolve().parents[1] / "configs" / "deploy_panda_ros2_vision.yaml"
    with pytest.raises(AdapterError, match="object_pose: null"):
        convert(tmp_path / "missing.mcap", AdapterConfig.from_yaml(vision_cfg), "local/x", tmp_path / "ds", ConvertOptions())
    assert not (tmp_path / "ds").exists()
    with pytest.raises(AdapterError, match="object_pose is null"):
        PandaRos2(PandaRos2Config(adapter_config=str(vision_cfg)))
