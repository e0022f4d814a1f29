"""Live ROS 2 over DDS on loopback: QoS mismatch, missing topics, and the closed-loop rehearsal."""

import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ.setdefault("CYCLONEDDS_URI", __import__("lerobot_grasp.deploy.sources", fromlist=["x"]).LOOPBACK_URI)

from lerobot_grasp.deploy.config import AdapterConfig, AdapterError  # noqa: E402
from lerobot_grasp.deploy.ros2_types import JointState  # noqa: E402
from lerobot_grasp.deploy.sources import DdsSource, dds_topic, participant, wait_for_topics  # noqa: E402

from test_deploy_export import POLICY  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = random.Random(os.getpid()).randint(120, 220)


@pytest.fixture(scope="module")
def dp():
    return participant(DOMAIN, loopback=True)


def test_qos_mismatch_and_missing_topic_are_named(dp):
    from cyclonedds.pub import DataWriter

    from lerobot_grasp.deploy.sources import ros_qos

    # A best-effort (sensor data) publisher; the config asks for a reliable subscription.
    writer = DataWriter(dp, dds_topic(dp, "/joint_states", "sensor_msgs/msg/JointState"), qos=ros_qos("sensor_data"))
    cfg = AdapterConfig.from_dict({"joint_states": {"topic": "/joint_states", "type": "sensor_msgs/msg/JointState", "qos": "reliable"}})
    src = DdsSource(cfg, dp=dp)
    with pytest.raises(AdapterError, match=r"(?s)/joint_states: QoS mismatch.*qos: sensor_data.*/cube_pose: no publisher"):
        wait_for_topics(src, 1.0)
    src.close()
    # The matching profile receives the data (reorders nothing: names travel with the values).
    ok = DdsSource(AdapterConfig(), dp=dp)
    deadline = time.monotonic() + 5
    while not writer.get_matched_subscriptions() and time.monotonic() < deadline:
        time.sleep(0.01)
    writer.write(JointState(name=["a"], position=[1.0]))
    got = []
    while not got and time.monotonic() < deadline:
        got = [m for m in ok.poll(0.2) if m[0] == "/joint_states"]
    assert got and list(got[0][1].name) == ["a"]
    assert any("/cube_pose: no publisher" in p for p in ok.health())
    ok.close()


def _rehearse(tmp_path, policy_dir: Path, cfg_path: Path, domain: int, episodes: int = 2):
    """Export ``policy_dir`` (ONNX), run the sim bridge (another process) and the runner over
    loopback DDS for ``episodes`` level-3 episodes: (bridge report, runner result, diagnostics)."""
    from lerobot_grasp.deploy.export import export_policy
    from lerobot_grasp.scripts.deploy import AdapterArgs, DeployConfig, PolicyArgs, deploy

    export_policy(policy_dir, tmp_path / "exp", formats=("onnx",))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    bridge = subprocess.Popen(
        [str(Path(sys.executable).parent / "lerobot-grasp-sim-bridge"), f"--adapter_config={cfg_path}",
         f"--episodes={episodes}", "--seed=1000", "--loopback=true", f"--out={tmp_path / 'bridge.json'}"],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        result = deploy(DeployConfig(policy=PolicyArgs(str(tmp_path / "exp"), "onnx"), adapter=AdapterArgs(str(cfg_path)),
                                     source="dds", loopback=True, episode_topic="/lerobot_grasp/episode",
                                     max_episodes=episodes, topic_wait_s=120, stats_out=str(tmp_path / "runner.json")))
        log, _ = bridge.communicate(timeout=120)
    finally:
        os.environ.pop("ROS_DOMAIN_ID", None)
        if bridge.poll() is None:
            bridge.kill()
    assert bridge.returncode == 0, log[-3000:]
    b = json.loads((tmp_path / "bridge.json").read_text())
    return b, result, f"bridge: {b}; runner: {result}"


def test_closed_loop_rehearsal_over_dds(tmp_path):
    """The sim bridge (another process) and the runner drive two level-3 episodes over DDS."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_deploy_loopback import in_sim_success

    b, result, diag = _rehearse(tmp_path, POLICY, ROOT / "configs" / "deploy_panda_ros2.yaml", DOMAIN + 1)
    assert b["episodes"] == 2 and b["bad_commands"] == 0, diag
    # The bridge got a command for (nearly) every state it sent (a loaded machine may miss a few).
    assert b["missed_ticks"] <= 0.2 * b["ticks"], diag
    assert result["episodes"] == 2 and not result["errors"], diag
    assert result["policy_steps"] >= 0.8 * 2 * 125, diag  # the policy ran at 25 Hz, every other 50 Hz tick
    assert result["latency"]["n"] > 300, diag
    if b["missed_ticks"] == 0 and result["holds"] == 0:  # ran exactly as in simulation: same outcome per seed
        assert b["successes"] == in_sim_success(POLICY, 1000, 2, 3), diag


def test_bridge_rates_beyond_the_training_physics_step(dp):
    """The sim robot publishes at 50 Hz on the training step (10 ms), and at 1 kHz on a 1 ms step."""
    from lerobot_grasp.deploy.bridge import SimBridge

    b50 = SimBridge(AdapterConfig(), rate_hz=50.0, dp=dp)
    assert (b50.env.sim.model.opt.timestep, b50.env.sim.frame_skip, b50.ticks_per_step) == (0.01, 2, 2)
    b1k = SimBridge(AdapterConfig(), rate_hz=1000.0, dp=dp)
    assert (b1k.env.sim.model.opt.timestep, b1k.env.sim.frame_skip, b1k.ticks_per_step) == (0.001, 1, 40)
    with pytest.raises(ValueError, match="rate_hz=60"):
        SimBridge(AdapterConfig(), rate_hz=60.0, dp=dp)


@pytest.mark.parametrize("rate_hz", [100.0, 1000.0])
def test_a_robot_faster_than_its_commands_keeps_moving_between_them(dp, rate_hz):
    """A 50 Hz command stream into a 100 Hz / 1 kHz sim robot: the arm travels as far per second as
    with a 50 Hz robot (the setpoint tracks the newest command on every tick, as a real joint
    interface does), not only on the ticks a command arrives (which made it half / 1/20 as fast)."""
    from lerobot_grasp.deploy.bridge import SimBridge

    def travel(bridge_rate):
        b = SimBridge(AdapterConfig(), rate_hz=bridge_rate, dp=dp)
        try:
            b.env.reset(seed=[3])
            q0 = b.env.sim.qpos[0, b.env.controller.arm_qadr].copy()
            target = q0 + np.array([0.5, 0, 0, 0, 0, 0, 0])
            ticks_per_cmd = int(round(bridge_rate / 50.0))
            for k in range(int(round(0.4 * bridge_rate))):  # 0.4 s
                if k % ticks_per_cmd == 0:  # a command every 20 ms (what _apply_commands stores)
                    b._arm_cmd, b._grip_cmd = target, 0.04
                b._follow()
                b.env.sim.step()
            return b.env.sim.qpos[0, b.env.controller.arm_qadr][0] - q0[0]
        finally:
            b.close()

    ref, fast = travel(50.0), travel(rate_hz)
    assert ref > 0.2
    assert abs(fast - ref) < 0.1 * ref, (ref, fast)


def test_camera_student_closed_loop_over_dds(tmp_path):
    """The camera-only student, exported with its CNN, drives the sim bridge from its two camera
    topics (sensor_msgs/Image) + joint states alone: no cube pose is published or read."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from bench_deploy_loopback import in_sim_success

    vision = ROOT / "policies" / "grasp_cube_vision"
    cfg_path = ROOT / "configs" / "deploy_panda_ros2_vision.yaml"
    cfg = AdapterConfig.from_yaml(cfg_path)
    assert cfg.object_pose is None and sorted(cfg.cameras) == ["front", "wrist"]
    b, result, diag = _rehearse(tmp_path, vision, cfg_path, DOMAIN + 3)
    assert b["episodes"] == 2 and b["bad_commands"] == 0, diag
    assert result["episodes"] == 2 and not result["errors"], diag
    assert result["policy_steps"] >= 0.8 * 2 * 125, diag  # camera frames arrived for (nearly) every policy step
    if b["missed_ticks"] == 0 and result["holds"] == 0:
        assert b["successes"] == in_sim_success(vision, 1000, 2, 3), diag


def test_a_state_policy_refuses_an_adapter_without_the_cube_pose():
    from lerobot_grasp.deploy.adapter import ObservationAdapter

    cfg = AdapterConfig.from_yaml(ROOT / "configs" / "deploy_panda_ros2_vision.yaml")
    adapter = ObservationAdapter(cfg, "ee_delta_pos_yaw")
    with pytest.raises(AdapterError, match="observation.environment_state.*object_pose: null"):
        adapter.check_policy({"observation.state": (26,), "observation.environment_state": (10,)}, 5, "grasp_cube")
    adapter.check_policy({"observation.images.front": (64, 64, 3), "observation.images.wrist": (64, 64, 3),
                          "observation.state": (26,)}, 5, "grasp_cube")  # the camera student: fine
    adapter.close()
