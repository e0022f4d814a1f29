"""Live DDS source robustness: a robot driver (publisher) that leaves and comes back, and what
``--loopback=true`` exposes on the network."""

import os
import random
import threading
import time

import pytest

os.environ.setdefault("CYCLONEDDS_URI", __import__("lerobot_grasp.deploy.sources", fromlist=["x"]).LOOPBACK_URI)

from lerobot_grasp.deploy.config import AdapterConfig  # noqa: E402
from lerobot_grasp.deploy.ros2_types import JointState  # noqa: E402
from lerobot_grasp.deploy.sources import DdsSource, dds_topic, participant, ros_qos  # noqa: E402

from test_deploy_export import POLICY  # noqa: E402

#: d1's private range (60-99), away from test_deploy_loopback's 120-220.
DOMAIN = random.Random(os.getpid()).randint(60, 99)


def _writer(dp, tc):
    from cyclonedds.pub import DataWriter

    return DataWriter(dp, dds_topic(dp, tc.topic, tc.type), qos=ros_qos(tc.qos, tc.type))


def _wait_matched(writer, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not writer.get_matched_subscriptions() and time.monotonic() < deadline:
        time.sleep(0.01)


def test_publisher_leaving_yields_no_invalid_sample():
    """A writer deleted (a robot driver exiting) delivers Cyclone's data-less "no writers" sample:
    poll() must hand only real messages to the adapter (it crashed on ``InvalidSample.name``)."""
    dp = participant(DOMAIN, loopback=True)
    cfg = AdapterConfig()
    src = DdsSource(cfg, dp=dp)
    for _round in range(2):  # leaves, comes back, leaves again
        w = _writer(participant(DOMAIN, loopback=True), cfg.joint_states)
        _wait_matched(w)
        w.write(JointState(name=["a"], position=[1.0]))
        got, deadline = [], time.monotonic() + 5
        while not got and time.monotonic() < deadline:
            got = [m for m in src.poll(0.1) if m[0] == cfg.joint_states.topic]
        assert got and list(got[0][1].name) == ["a"]
        w._delete(w._ref)  # the publisher leaves
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline:
            for topic, msg, _t in src.poll(0.1):
                assert hasattr(msg, "name"), f"{topic}: {type(msg).__name__} handed to the adapter"
        assert any(p.startswith(f"{cfg.joint_states.topic}: no publisher") for p in src.health())
    src.close()


class _ListSink:
    def __init__(self):
        self.sent = []

    def send(self, cmds, now_ns):
        if cmds:
            self.sent.append(time.monotonic())

    def close(self):
        pass


def test_runner_holds_reports_and_resumes_when_the_publisher_returns(tmp_path):
    """The runner over DDS while the robot's publishers leave for 1.5 s and come back (new writers):
    it keeps running, reports the topics stale during the outage, and acts again afterwards."""
    from lerobot_grasp.deploy.bridge import sim_state_messages
    from lerobot_grasp.deploy.export import export_policy
    from lerobot_grasp.deploy.runner import DeployRunner, load_deploy_policy, run_live

    from deploy_helpers import make_env

    export_policy(POLICY, tmp_path / "exp", formats=("onnx",))
    cfg = AdapterConfig()
    dp = participant(DOMAIN + 100, loopback=True)
    src = DdsSource(cfg, dp=dp)
    runner = DeployRunner(load_deploy_policy(tmp_path / "exp", "onnx"), cfg)
    sink = _ListSink()
    env = make_env()
    env.reset(seed=[0])
    phases: dict[str, float] = {}
    stop = threading.Event()

    def robot():
        robot_dp = participant(DOMAIN + 100, loopback=True)
        for phase in ("first", "second"):
            writers = {tc.topic: _writer(robot_dp, tc) for tc in (cfg.joint_states, cfg.object_pose)}
            for w in writers.values():
                _wait_matched(w)
            phases[phase] = time.monotonic()
            end = time.monotonic() + 1.5
            while time.monotonic() < end and not stop.is_set():
                for topic, _type, m in sim_state_messages(env, cfg, time.time_ns()):
                    writers[topic].write(m)
                time.sleep(0.02)
            for w in writers.values():
                w._delete(w._ref)  # the driver exits: its writers leave
            phases[phase + "_end"] = time.monotonic()
            time.sleep(1.5)  # under the 2 s forward clock-jump tolerance (longer outages: runner.py/sync.py)

    status: list[tuple[float, str]] = []
    t = threading.Thread(target=robot, daemon=True)
    t.start()
    try:
        result = run_live(runner, src, sink, duration_s=6.5, status_every_s=0.25, on_status=lambda line: status.append((time.monotonic(), line)))
    finally:
        stop.set()
        t.join(10)
        src.close()
        runner.close()
        env.close()
    diag = f"phases {phases}; status {status}; result {result}"
    assert "second" in phases, diag
    assert not result["errors"], diag
    acted_first = [s for s in sink.sent if phases["first"] <= s <= phases["first_end"] + 0.1]
    acted_second = [s for s in sink.sent if phases["second"] <= s <= phases["second_end"] + 0.1]
    assert acted_first and acted_second, diag  # acted before the outage, and again after it
    outage = [line for ts, line in status if phases["first_end"] + 0.5 < ts < phases["second"] - 0.1]
    assert outage and all("stale -" not in line for line in outage), diag  # the outage is reported
