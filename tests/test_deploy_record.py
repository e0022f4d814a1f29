"""``lerobot-record --robot.type=panda_ros2 --teleop.type=panda_ros2_leader``: LeRobot's own recorder
against the sim bridge (another process) over loopback DDS, driven by a leader arm publishing
``sensor_msgs/JointState`` at 100 Hz with jitter, a silent spell and a driver restart mid-episode."""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds")

from lerobot_grasp.deploy.ros2_types import Header, JointState, Time  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, np.pi / 4])
NAMES = [f"panda_joint{i}" for i in range(1, 8)] + ["panda_finger_joint1"]
#: leader script, seconds after recording starts: (t_end, joint-1 offset, joint-7 offset, finger [m])
PLAN = [(2.6, 0.30, -0.25, 0.04), (4.0, 0.30, -0.25, 0.015), (6.0, 0.10, -0.25, 0.015)]
SILENT = (2.6, 3.4)  # the leader publishes nothing (e.g. its USB link drops) ...
RESTART_AT = 3.4  # ... then its driver comes back as a new DDS writer


def _leader_target(t: float) -> np.ndarray:
    for t_end, d1, d7, finger in PLAN:
        if t < t_end:
            break
    q = HOME.copy()
    q[0] += d1 * min(1.0, max(t, 0.0) / 1.5) if t < 4.0 else d1  # a ramp, then steps
    q[6] += d7 * min(1.0, max(t, 0.0) / 1.5)
    return np.append(q, finger)


class Leader(threading.Thread):
    """A leader-arm driver: its own DDS participant and writer, 100 Hz with +-3 ms jitter."""

    def __init__(self, domain: int, log_path: Path):
        super().__init__(daemon=True)
        self.domain, self.log_path = domain, log_path
        self.stop, self.t0, self.sent = threading.Event(), None, []

    def _writer(self, dp):
        from cyclonedds.pub import DataWriter

        from lerobot_grasp.deploy.sources import dds_topic, ros_qos

        return DataWriter(dp, dds_topic(dp, "/leader/joint_states", "sensor_msgs/msg/JointState"), qos=ros_qos("default"))

    def run(self):
        from lerobot_grasp.deploy.sources import participant

        dp = participant(self.domain, loopback=True)
        w, restarted, rng = self._writer(dp), False, random.Random(0)
        while not self.stop.is_set():
            if self.t0 is None and "Recording episode" in self.log_path.read_text():
                self.t0 = time.monotonic()
            t = -1.0 if self.t0 is None else time.monotonic() - self.t0
            if SILENT[0] <= t < SILENT[1]:
                if w is not None:
                    del w  # the driver dies: its writer leaves the graph
                    w = None
            else:
                if w is None:
                    w, restarted = self._writer(dp), True
                v = _leader_target(t) if t >= 0 else np.append(HOME, 0.04)
                ns = time.time_ns()
                w.write(JointState(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                                   name=NAMES, position=[float(x) for x in v], velocity=[0.0] * 8, effort=[]))
                self.sent.append((t, v))
            time.sleep(0.01 + rng.uniform(-0.003, 0.003))
        assert restarted or self.t0 is None


def test_lerobot_record_with_the_panda_ros2_robot_and_a_ros2_leader(tmp_path, monkeypatch):
    from lerobot_grasp.deploy.robot import ACTION_NAMES, OBS_NAMES
    from lerobot_grasp.deploy.sources import LOOPBACK_URI
    from lerobot_grasp.deploy.safety import JOINT_VEL_LIMIT

    domain = random.Random(os.getpid()).randint(100, 119)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), CYCLONEDDS_URI=LOOPBACK_URI, MUJOCO_GL="egl")
    env.pop("DISPLAY", None)
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("CYCLONEDDS_URI", LOOPBACK_URI)
    cfg_path = REPO / "configs" / "deploy_panda_ros2.yaml"
    root, log_path = tmp_path / "demos", tmp_path / "record.log"
    log_path.write_text("")
    bridge = subprocess.Popen(
        [str(BIN / "lerobot-grasp-sim-bridge"), f"--adapter_config={cfg_path}", "--episodes=1", "--seed=7",
         "--episode_length_s=30", "--loopback=true", "--wait_runner_s=120"], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO)
    leader = Leader(domain, log_path)
    leader.start()
    rec = None
    try:
        with log_path.open("w") as log:
            rec = subprocess.Popen(
                [str(BIN / "lerobot-record"), "--robot.type=panda_ros2", f"--robot.adapter_config={cfg_path}",
                 "--robot.loopback=true", "--robot.connect_timeout_s=120", "--teleop.type=panda_ros2_leader",
                 "--teleop.loopback=true", "--teleop.gripper_joint=panda_finger_joint1",
                 "--dataset.repo_id=local/leader_demos", f"--dataset.root={root}", "--dataset.fps=25",
                 "--dataset.num_episodes=1", "--dataset.episode_time_s=6", "--dataset.reset_time_s=0",
                 "--dataset.single_task=Grasp the red cube and lift it.", "--dataset.push_to_hub=false",
                 "--play_sounds=false"],
                stdout=log, stderr=subprocess.STDOUT, cwd=REPO, env=env)
            assert rec.wait(timeout=300) == 0, log_path.read_text()[-4000:]
    finally:
        leader.stop.set()
        leader.join(timeout=10)
        for proc in (rec, bridge):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
    text = log_path.read_text()
    assert leader.t0 is not None, text[-3000:]
    # the silent leader was noticed and held, its restart picked up (LeRobot logs to the same stream)
    assert "holding the last target" in text and "leader samples flow again" in text, text[-3000:]

    info = json.loads((root / "meta" / "info.json").read_text())
    assert info["robot_type"] == "panda_ros2"
    assert info["features"]["action"]["names"] == ACTION_NAMES
    assert info["features"]["observation.state"]["names"] == OBS_NAMES
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset("local/leader_demos", root=root)
    assert ds.num_episodes == 1 and 140 <= ds.num_frames <= 152, ds.num_frames  # 6 s at 25 fps
    act = np.stack([ds[i]["action"].numpy() for i in range(ds.num_frames)]).astype(float)
    state = np.stack([ds[i]["observation.state"].numpy() for i in range(ds.num_frames)]).astype(float)
    t = np.arange(ds.num_frames) / 25.0
    q_obs = state[:, :7]
    grip_obs = state[:, OBS_NAMES.index("gripper.opening")]
    # the recorded actions are the sent (safety-filtered) commands: never a step over the velocity limit
    assert np.all(np.abs(np.diff(act[:, :7], axis=0)) <= JOINT_VEL_LIMIT / 25 + 1e-6)
    # ... they reach the leader's targets, and the arm follows them
    at = lambda s: int(round(s * 25))  # noqa: E731
    np.testing.assert_allclose(act[at(2.3), [0, 6]], HOME[[0, 6]] + [0.30, -0.25], atol=0.02)
    np.testing.assert_allclose(q_obs[at(2.5), [0, 6]], HOME[[0, 6]] + [0.30, -0.25], atol=0.06)
    assert np.abs(q_obs[at(2.5), 1:6] - HOME[1:6]).max() < 0.06
    # while the leader is silent the target is held: a long run of identical commands
    silent = slice(at(SILENT[0] + 0.4), at(SILENT[1] - 0.1))
    assert np.ptp(act[silent, :7], axis=0).max() < 1e-6
    # after the restart: the new leader targets (joint 1 back to +0.10, fingers closing to 15 mm)
    np.testing.assert_allclose(act[at(5.6), 0], HOME[0] + 0.10, atol=0.02)
    assert q_obs[-1, 0] < HOME[0] + 0.2
    # gripper.opening is the distance between the fingers (2 x the per-finger command)
    assert act[-1, 7] == pytest.approx(0.015, abs=1e-6) and grip_obs[-1] < 0.035 and grip_obs[at(2.0)] > 0.075
    assert t[-1] > 5.5
