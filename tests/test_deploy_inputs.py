"""Deployment inputs the first deploy tests left out (issue item 11).

* a TF tree of several edges (``/tf`` and ``/tf_static``, written by the ``mcap_ros2`` writer, not
  ours): the cube pose in the robot base frame is the composed transform;
* a separate gripper-state topic (``gripper_states``), also in deg/mm with a PoseStamped cube pose;
* the ``interpolate`` command mode: commands between the policy's targets at the control rate;
* the ``panda_ros2`` LeRobot robot against the sim bridge over loopback DDS.

Covered elsewhere (not repeated here): degrees / millimetres through a TF edge (``test_deploy_adapter.py::
test_units_tf_and_static_transform``), ONNX / TorchScript vs PyTorch actions
(``test_deploy_export.py::test_parity_on_env_rollout``), ONNX in a live runner
(``test_deploy_dds_source.py``), the 1 kHz joint-state schedule and the timer tick
(``test_deploy_runner_schedule.py``).
"""

import math

import numpy as np

from deploy_helpers import DT, T0, make_env
from lerobot_grasp.deploy.adapter import ObservationAdapter
from lerobot_grasp.deploy.bridge import sim_state_messages
from lerobot_grasp.deploy.commands import parse_positions
from lerobot_grasp.deploy.config import AdapterConfig
from lerobot_grasp.deploy.ros2_types import Header, JointState, ns_to_stamp
from lerobot_grasp.deploy.runner import DeployRunner, LoadedPolicy
from lerobot_grasp.deploy.sources import RecordingSource


def _rot(q):
    """Rotation matrix of a unit quaternion (w, x, y, z), written out (independent of MuJoCo)."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def _quat_of(R):
    """(w, x, y, z) of a rotation matrix (Shepperd), w >= 0."""
    t = np.trace(R)
    if t > 0:
        s = 2 * math.sqrt(1 + t)
        q = np.array([s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2 * math.sqrt(1 + R[i, i] - R[j, j] - R[k, k])
        q = np.zeros(4)
        q[1 + i] = s / 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    return q if q[0] >= 0 else -q


def _T(pos, quat):
    T = np.eye(4)
    T[:3, :3] = _rot(quat)
    T[:3, 3] = pos
    return T


def _sim_steps(steps, seed, action_mode="ee_delta_pos_yaw"):
    """(stamp, env observation, sim messages) per step of a random-action episode."""
    env = make_env(action_mode)
    obs, _ = env.reset(seed=[seed])
    rng = np.random.default_rng(seed)
    cfg = AdapterConfig()
    out = []
    for k in range(steps):
        t = T0 + k * DT
        out.append((t, {key: v[0].copy() for key, v in obs.items()}, sim_state_messages(env, cfg, t)))
        obs, *_ = env.step(rng.uniform(-0.6, 0.6, (1, 5)))
    env.close()
    return out


def _tf_dict(parent, child, T, t):
    q = _quat_of(T[:3, :3])
    return {"header": {"stamp": {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000}, "frame_id": parent},
            "child_frame_id": child,
            "transform": {"translation": dict(zip("xyz", map(float, T[:3, 3]))),
                          "rotation": {"w": float(q[0]), "x": float(q[1]), "y": float(q[2]), "z": float(q[3])}}}


def test_cube_pose_through_a_tf_tree_written_by_mcap_ros2(tmp_path):
    """world -> panda_link0 -> camera -> cube as /tf_static and /tf transforms (several edges a
    message, the ``mcap_ros2`` writer): the adapter's cube pose in the base frame is
    base_T_camera @ camera_T_cube, and the other edges (world -> base, camera -> marker) change nothing."""
    from mcap_ros2.writer import Writer

    from lerobot_grasp.deploy.ros2_types import msgdef

    steps = _sim_steps(12, seed=7)
    T_wb = _T([1.0, 2.0, 0.0], [math.cos(0.6), 0.0, 0.0, math.sin(0.6)])  # world -> base: must not enter
    T_bc = _T([0.45, -0.55, 0.8], _quat_of(_rot([math.cos(0.5), 0, 0, math.sin(0.5)]) @ _rot([math.cos(1.1), math.sin(1.1), 0, 0])))
    base_T_cube = []
    path = tmp_path / "tree.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        sch = {n: w.register_msgdef(n, msgdef(n)) for n in ("tf2_msgs/msg/TFMessage", "sensor_msgs/msg/JointState")}
        t_first = steps[0][0]
        w.write_message("/tf_static", sch["tf2_msgs/msg/TFMessage"],
                        {"transforms": [_tf_dict("world", "panda_link0", T_wb, t_first),
                                        _tf_dict("panda_link0", "camera", T_bc, t_first)]}, t_first, t_first)
        for t, _obs, msgs in steps:
            pose = msgs[0][2].pose
            T_bo = _T([pose.position.x, pose.position.y, pose.position.z],
                      [pose.orientation.w, pose.orientation.x, pose.orientation.y, pose.orientation.z])
            base_T_cube.append(T_bo)
            T_co = np.linalg.inv(T_bc) @ T_bo  # what a camera-mounted tracker reports
            w.write_message("/tf", sch["tf2_msgs/msg/TFMessage"],
                            {"transforms": [_tf_dict("world", "panda_link0", T_wb, t),
                                            _tf_dict("camera", "marker", _T([0.1, 0.1, 0.1], [1, 0, 0, 0]), t),
                                            _tf_dict("camera", "cube", T_co, t)]}, t, t)
            js = msgs[1][2]
            w.write_message("/joint_states", sch["sensor_msgs/msg/JointState"],
                            {"header": {"stamp": {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000}, "frame_id": ""},
                             "name": list(js.name), "position": list(js.position), "velocity": list(js.velocity),
                             "effort": []}, t, t)
        w.finish()

    cam = T_bc[:3, 3].tolist() + _quat_of(T_bc[:3, :3]).tolist()
    cfg = AdapterConfig.from_dict({
        "object_pose": {"topic": "/tf", "type": "tf2_msgs/msg/TFMessage"}, "tf_parent": "camera", "tf_child": "cube",
        "static_transforms": {"camera": cam},
    })
    ad = ObservationAdapter(cfg, "ee_delta_pos_yaw")
    n = 0
    for topic, msg, t in RecordingSource(path).messages():
        ad.push(topic, msg, t)
        if topic != "/joint_states":
            continue
        k = (t - T0) // DT
        o = ad.observation()
        assert o is not None
        composed = base_T_cube[k]
        np.testing.assert_allclose(o.env_state[:3], composed[:3, 3], atol=1e-9, rtol=0)
        q = _quat_of(composed[:3, :3])
        assert min(np.abs(o.env_state[3:7] - q).max(), np.abs(o.env_state[3:7] + q).max()) < 1e-9
        np.testing.assert_allclose(o.env_state, steps[k][1]["environment_state"], atol=1e-9, rtol=0)
        n += 1
    ad.close()
    assert n == len(steps)


def test_fingers_from_a_separate_gripper_topic():
    """``gripper_states``: the fingers come from that topic (not from ``joint_states``, which here
    carries wrong finger values or none), and a stale gripper topic makes the observation wait."""
    steps = _sim_steps(6, seed=2)
    cfg = AdapterConfig.from_dict({
        "gripper_states": {"topic": "/franka_gripper/joint_states", "type": "sensor_msgs/msg/JointState", "max_age_s": 0.2},
    })
    ad = ObservationAdapter(cfg, "ee_delta_pos_yaw")
    for k, (t, obs, msgs) in enumerate(steps):
        pose, js = msgs[0][2], msgs[1][2]
        arm = JointState(header=js.header, name=list(js.name[:7]), position=list(js.position[:7]), velocity=list(js.velocity[:7]))
        if k % 2:  # the arm driver also lists the fingers, wrongly (e.g. a stale mimic joint): ignored
            arm = JointState(header=js.header, name=list(js.name), position=list(js.position[:7]) + [0.0, 0.0],
                             velocity=list(js.velocity))
        grip = JointState(header=js.header, name=list(js.name[7:]), position=list(js.position[7:]), velocity=list(js.velocity[7:]))
        ad.push("/cube_pose", pose, t)
        ad.push("/franka_gripper/joint_states", grip, t)
        ad.push("/joint_states", arm, t)
        o = ad.observation()
        assert o is not None
        np.testing.assert_allclose(o.fingers, js.position[7:], atol=1e-12, rtol=0)
        assert np.abs(o.fingers).min() > 1e-3  # not the zeros joint_states carried
        if k == 0:  # agent_pos as the env builds it (the previous action is the env's reset one then)
            ad.kin.controller.last_action[0] = np.array([0, 0, 0, 0, 1.0])
            o = ad.observation()
            np.testing.assert_allclose(o.state, obs["agent_pos"], atol=1e-9, rtol=0)
        np.testing.assert_allclose(o.env_state, obs["environment_state"], atol=1e-9, rtol=0)
    # the gripper driver stops: after max_age_s (0.2 s) the observation waits for it
    t_last, _obs, msgs = steps[-1]
    js = msgs[1][2]
    arm = JointState(header=js.header, name=list(js.name[:7]), position=list(js.position[:7]), velocity=list(js.velocity[:7]))
    for j in range(1, 8):
        t = t_last + j * DT
        pose = msgs[0][2]
        ad.push("/cube_pose", type(pose)(header=Header(stamp=ns_to_stamp(t), frame_id=pose.header.frame_id), pose=pose.pose), t)
        ad.push("/joint_states", JointState(header=Header(stamp=ns_to_stamp(t), frame_id=""), name=arm.name,
                                            position=arm.position, velocity=arm.velocity), t)
        o = ad.observation()
        if j * DT <= 200_000_000:
            assert o is not None, j
        else:
            assert o is None, j
            assert ad.stale_topics() == ["/franka_gripper/joint_states"]
    ad.close()


def test_interpolate_mode_steps_between_policy_targets():
    """At 100 Hz with a 25 Hz policy, ``interpolate`` sends prev + (j/4) (target - prev), j = 1..4,
    on the ticks of a policy period; ``hold`` sends the target on all of them (same inputs)."""
    def make(mode):
        calls = []

        def policy_fn(state, env_state):  # alternating actions: the targets move back and forth
            calls.append(1)
            return np.array([0.3, -0.2, 0.15, 0.0, 1.0]) * (1 if len(calls) % 2 else -0.5)

        pol = LoadedPolicy(policy_fn, {"observation.state": (26,), "observation.environment_state": (10,)}, 5,
                           "ee_delta_pos_yaw", 25.0, "sine")
        return DeployRunner(pol, AdapterConfig(), rate_hz=rate_hz, mode=mode)

    rate_hz = 100.0
    cfg = AdapterConfig()
    env = make_env()
    env.reset(seed=[9])
    runners = {m: make(m) for m in ("hold", "interpolate")}
    sent = {m: [] for m in runners}
    tick = round(1e9 / rate_hz)
    for k in range(4 * 6 + 1):
        t = T0 + k * tick
        msgs = [(topic, m, t) for topic, _r, m in sim_state_messages(env, cfg, t)]  # a robot standing still
        for mode, r in runners.items():
            r.push(msgs)
            cmds = r.tick(t + 1_000_000)
            sent[mode].append(parse_positions(cmds[0][2], cfg.robot.joint_names))
    for r in runners.values():
        assert r.stats.policy_steps == 7 and r.stats.holds == 0 and r.safety.clamped == 0
        r.close()
    env.close()
    hold, interp = np.array(sent["hold"]), np.array(sent["interpolate"])
    # hold: the target changes on policy ticks (k = 0, 4, 8, ...) only (small actions: no velocity clipping)
    for n in range(1, 6):
        p = 4 * n
        assert np.abs(hold[p] - hold[p - 1]).max() > 1e-3
        assert np.allclose(hold[p:p + 4], hold[p], atol=1e-12)
    # interpolate: linear steps from the previous target to the new one over the period
    for n in range(1, 6):
        p = 4 * n
        prev, target = hold[p - 1], hold[p]
        for j in range(4):
            np.testing.assert_allclose(interp[p + j], prev + (j + 1) / 4 * (target - prev), atol=1e-9, rtol=0)


def test_panda_ros2_robot_drives_the_sim_bridge_over_dds(monkeypatch):
    """``--robot.type=panda_ros2`` as LeRobot's recorders use it (``make_robot_from_config``, connect,
    get_observation / send_action at 25 Hz) against the sim bridge (another process) on loopback DDS:
    the observation has the robot's feature names and the sim's state, and joint targets move the sim arm.

    The robot opens no episode-topic reader: the bridge serves it anyway (it used to wait for one).
    ``lerobot-record`` with this robot and a leader arm: tests/test_deploy_record.py.
    """
    import os
    import random
    import subprocess
    import sys
    import time
    from pathlib import Path

    from lerobot.robots.utils import make_robot_from_config

    from lerobot_grasp.deploy.config_robot import PandaRos2Config
    from lerobot_grasp.deploy.robot import ACTION_NAMES, OBS_NAMES
    from lerobot_grasp.deploy.sources import LOOPBACK_URI

    root = Path(__file__).resolve().parents[1]
    domain = random.Random(os.getpid()).randint(20, 59)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("CYCLONEDDS_URI", os.environ.get("CYCLONEDDS_URI", LOOPBACK_URI))
    cfg_path = root / "configs" / "deploy_panda_ros2.yaml"
    bridge = subprocess.Popen(
        [str(Path(sys.executable).parent / "lerobot-grasp-sim-bridge"), f"--adapter_config={cfg_path}", "--episodes=1",
         "--seed=5", "--loopback=true", "--wait_runner_s=120"],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=root)
    robot = None
    try:
        robot = make_robot_from_config(PandaRos2Config(adapter_config=str(cfg_path), loopback=True, connect_timeout_s=120,
                                                       observation_timeout_s=1.0))
        assert type(robot).__name__ == "PandaRos2"
        robot.connect()
        obs = robot.get_observation()
        assert list(obs) == OBS_NAMES == list(robot.observation_features)
        q0 = np.array([obs[f"joint{i}.pos"] for i in range(1, 8)])
        assert np.all(np.abs(q0) < 3.0) and 0.0 <= obs["gripper.opening"] <= 0.08 + 1e-6
        assert -0.05 < obs["cube.z"] < 0.15  # the cube on the table, in the robot base frame
        goal = q0 + np.array([0.15, 0.0, 0.0, 0.0, 0.0, 0.0, -0.15])
        period = 1.0 / 25
        for _ in range(30):  # 1.2 s at 25 Hz: the rate lerobot-record calls send_action at
            t = time.perf_counter()
            obs = robot.get_observation()
            sent = robot.send_action({**{n: float(v) for n, v in zip(ACTION_NAMES[:-1], goal)}, ACTION_NAMES[-1]: 0.04})
            assert list(sent) == ACTION_NAMES
            time.sleep(max(0.0, period - (time.perf_counter() - t)))
        obs = robot.get_observation()
        q1 = np.array([obs[f"joint{i}.pos"] for i in range(1, 8)])
        # the sim arm followed the targets (within the velocity limits): most of the way, the right way
        assert q1[0] - q0[0] > 0.1 and q0[6] - q1[6] > 0.1, (q0, q1)
        assert np.abs(q1[1:6] - q0[1:6]).max() < 0.05, (q0, q1)
    finally:
        if robot is not None:
            robot.disconnect()
        bridge.kill()
        log, _ = bridge.communicate(timeout=30)


def test_degrees_and_millimetres_on_pose_and_gripper_topics():
    """units deg/mm with a PoseStamped cube pose and a separate gripper topic (the TF path is in
    test_deploy_adapter.py): the same observation as the rad/m messages of the same state."""
    steps = _sim_steps(5, seed=4)
    grip_topic = {"topic": "/franka_gripper/joint_states", "type": "sensor_msgs/msg/JointState"}
    si = ObservationAdapter(AdapterConfig.from_dict({"gripper_states": grip_topic}), "ee_delta_pos_yaw")
    mm = ObservationAdapter(AdapterConfig.from_dict({"gripper_states": grip_topic, "units": {"angle": "deg", "length": "mm"}}),
                            "ee_delta_pos_yaw")
    d = 180 / math.pi
    for t, _obs, msgs in steps:
        pose, js = msgs[0][2], msgs[1][2]
        p = pose.pose.position
        pose_mm = type(pose)(header=pose.header, pose=type(pose.pose)(type(p)(p.x * 1e3, p.y * 1e3, p.z * 1e3), pose.pose.orientation))
        for ad, a, lng, pz in ((si, 1.0, 1.0, pose), (mm, d, 1e3, pose_mm)):
            ad.push("/cube_pose", pz, t)
            ad.push("/franka_gripper/joint_states", JointState(header=js.header, name=list(js.name[7:]),
                                                               position=[v * lng for v in js.position[7:]],
                                                               velocity=[v * lng for v in js.velocity[7:]]), t)
            ad.push("/joint_states", JointState(header=js.header, name=list(js.name[:7]),
                                                position=[v * a for v in js.position[:7]],
                                                velocity=[v * a for v in js.velocity[:7]]), t)
        o_si, o_mm = si.observation(), mm.observation()
        assert o_si is not None and o_mm is not None
        np.testing.assert_allclose(o_mm.state, o_si.state, atol=1e-9, rtol=0)
        np.testing.assert_allclose(o_mm.env_state, o_si.env_state, atol=1e-9, rtol=0)
        np.testing.assert_allclose(o_mm.dq, o_si.dq, atol=1e-9, rtol=0)
        assert np.abs(o_si.fingers).min() > 1e-3  # fingers open: a missing mm scale would show
    si.close()
    mm.close()
