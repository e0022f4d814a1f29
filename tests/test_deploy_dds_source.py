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
DOMAIN = random.Random(os.getpid()).randint(60, 69)  # + 0, 10, 20, 30 below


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
    dp = participant(DOMAIN + 10, loopback=True)
    src = DdsSource(cfg, dp=dp)
    runner = DeployRunner(load_deploy_policy(tmp_path / "exp", "onnx"), cfg)
    sink = _ListSink()
    env = make_env()
    env.reset(seed=[0])
    phases: dict[str, float] = {}
    stop = threading.Event()

    def robot():
        robot_dp = participant(DOMAIN + 10, loopback=True)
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


def _udp_sockets() -> dict[int, tuple[str, int]]:
    """fd -> (address, port) of this process's UDP sockets (what ``ss -ulpn`` lists for it)."""
    import socket

    out = {}
    for name in os.listdir("/proc/self/fd"):
        try:
            if not os.readlink(f"/proc/self/fd/{name}").startswith("socket:"):
                continue
            s = socket.socket(fileno=os.dup(int(name)))
        except OSError:
            continue
        with s:
            if s.type == socket.SOCK_DGRAM and s.family in (socket.AF_INET, socket.AF_INET6):
                out[int(name)] = s.getsockname()[:2]
    return out


def _outside_address():
    """An IPv4 address of this host on an interface other than loopback, or None."""
    import psutil
    import socket

    for name, addrs in psutil.net_if_addrs().items():
        for a in addrs:
            if name != "lo" and a.family == socket.AF_INET and not a.address.startswith("127."):
                return a.address
    return None


def test_loopback_exposes_nothing_beyond_127_0_0_1():
    """``--loopback=true``: no socket of the participant takes traffic from another interface. Cyclone
    binds its receive sockets to 0.0.0.0 whatever the interface setting (on main: 0.0.0.0:PORT, open
    to any host that reaches this one); each must be pinned to lo and filtered to 127/8. On a host
    with another interface, a datagram sent to its address -- what a participant there sends -- does
    not get through that restriction, one to 127.0.0.1 does."""
    import socket

    before = set(_udp_sockets())
    dp = participant(DOMAIN + 20, loopback=True)
    mine = {fd: addr for fd, addr in _udp_sockets().items() if fd not in before}
    assert mine, "the participant opened no UDP socket"
    exposed = []
    for fd, (addr, port) in mine.items():
        with socket.socket(fileno=os.dup(fd)) as s:
            dev = s.getsockopt(socket.SOL_SOCKET, socket.SO_BINDTODEVICE, 16).rstrip(b"\0")
            filtered = bool(s.getsockopt(socket.SOL_SOCKET, 26, 64))  # SO_GET_FILTER: the attached program
        if not addr.startswith("127.") and (dev != b"lo" or not filtered):
            exposed.append(f"{addr}:{port} (device {dev.decode() or 'any'}, filter {'yes' if filtered else 'no'})")
    assert not exposed, f"the loopback participant takes traffic from every interface: {exposed}"
    del dp
    outside = _outside_address()
    if outside is None:
        pytest.skip("this host has only the loopback interface: checked the bound sockets only")
    from lerobot_grasp.deploy.sources import restrict_to_loopback

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("0.0.0.0", 0))  # as Cyclone binds
        rx.settimeout(0.3)
        restrict_to_loopback([rx.fileno()])
        for dst, delivered in ((outside, False), ("127.0.0.1", True)):
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                tx.bind((dst, 0))
                tx.sendto(b"rtps?", (dst, rx.getsockname()[1]))
            try:
                got = rx.recv(16) == b"rtps?"
            except TimeoutError:
                got = False
            assert got == delivered, f"datagram to {dst}: {'delivered' if got else 'dropped'}"


def test_sim_bridge_survives_the_runner_leaving():
    """The robot side (sim bridge): a command publisher (runner) leaving is no command, no crash."""
    import numpy as np

    from lerobot_grasp.deploy.bridge import SimBridge
    from lerobot_grasp.deploy.commands import command_messages

    dp = participant(DOMAIN + 30, loopback=True)
    cfg = AdapterConfig()
    bridge = SimBridge(cfg, dp=dp)
    arm = next(m for m in command_messages(cfg, np.zeros(7), 0.04, 0.04) if m[0] == cfg.commands.arm.topic)
    w = _writer(participant(DOMAIN + 30, loopback=True), cfg.commands.arm)
    _wait_matched(w)
    w.write(arm[2])
    deadline, n = time.monotonic() + 5, 0
    while not n and time.monotonic() < deadline:
        time.sleep(0.05)
        n = bridge._apply_commands()
    assert n == 1
    w._delete(w._ref)  # the runner exits: a data-less "no writers" sample follows
    time.sleep(0.5)
    assert bridge._apply_commands() == 0 and bridge.bad_commands == 0
    bridge.close()
