"""The runner's schedule at any joint-state rate, outages vs clock jumps, live reasons, exit codes."""

import copy
import logging
import subprocess
import sys
import time

import numpy as np
import pytest

from deploy_helpers import T0, make_env
from lerobot_grasp.deploy.bridge import sim_state_messages
from lerobot_grasp.deploy.config import AdapterConfig
from lerobot_grasp.deploy.ros2_types import Header, msgdef, ns_to_stamp, to_dict
from lerobot_grasp.deploy.runner import DeployRunner, LoadedPolicy, run_live

FEATS = {"observation.state": (26,), "observation.environment_state": (10,)}
MS = 1_000_000
JS, CUBE = "/joint_states", "/cube_pose"


@pytest.fixture(scope="module")
def base_msgs():
    env = make_env()
    env.reset(seed=[4])
    out = {topic: (rtype, m) for topic, rtype, m in sim_state_messages(env, AdapterConfig(), T0)}
    env.close()
    return out


def at(msg, t):
    msg = copy.deepcopy(msg)
    msg.header = Header(stamp=ns_to_stamp(t), frame_id=msg.header.frame_id)
    return msg


def stamps(rate_hz, t_start, t_end, jitter, rng):
    period = 1e9 / rate_hz
    n = int((t_end - t_start) / period)
    out = [t_start + round(i * period + (rng.uniform(-jitter, jitter) * period if i else 0)) for i in range(n)]
    return sorted(set(out))


class Recorder:
    """A runner whose policy records the joint-state stamp each policy step was built on."""

    def __init__(self, rate_hz=50.0, mode="hold"):
        self.policy_stamps, self.tick_stamps = [], []
        self.runner = DeployRunner(LoadedPolicy(self._fn, FEATS, 5, "ee_delta_pos_yaw", 25.0, "zero"),
                                   AdapterConfig(), rate_hz=rate_hz, mode=mode)
        ad = self.runner.adapter
        self._last = None
        obs_fn, mq_fn = ad.observation, ad.measured_q

        def observation(trigger=None, with_images=True):
            self._last = (trigger or ad.latest_trigger()).stamp_ns
            return obs_fn(trigger, with_images)

        def measured_q(trigger):
            self._last = trigger.stamp_ns
            return mq_fn(trigger)

        ad.observation, ad.measured_q = observation, measured_q
        self.resets = 0
        reset = self.runner.kin.reset_controller

        def counting_reset(*a, **k):
            self.resets += 1
            return reset(*a, **k)

        self.runner.kin.reset_controller = counting_reset

    def _fn(self, state, env_state):
        self.policy_stamps.append(self._last)
        return np.zeros(5)

    def feed(self, messages):
        """Drive the runner as run_recording does: a tick when a joint state makes one due."""
        held = 0
        for topic, msg, t in messages:
            if self.runner.push([(topic, msg, t)]) and self.runner.wants_tick():
                self._last = None
                holds = self.runner.stats.holds
                cmds = self.runner.tick(t)
                held += self.runner.stats.holds - holds
                if cmds is not None and self._last is not None:
                    self.tick_stamps.append(self._last)
        return held


def dedup(values):
    return [v for i, v in enumerate(values) if i == 0 or v != values[i - 1]]


def freshest(js_stamps, t):
    older = [s for s in js_stamps if s <= t]
    return older[-1] if older else None


@pytest.mark.parametrize("js_hz", [30, 100, 1000])
def test_ticks_stay_on_the_control_period_at_any_source_rate(base_msgs, js_hz):
    rng = np.random.default_rng(js_hz)
    end = T0 + 2_000 * MS
    js_t = stamps(js_hz, T0, end, 0.3, rng)
    cube_t = stamps(30, T0, end, 0.2, rng)
    msgs = [(JS, at(base_msgs[JS][1], t), t + 2 * MS) for t in js_t]
    msgs += [(CUBE, at(base_msgs[CUBE][1], t), t + 1 * MS) for t in cube_t]
    msgs.sort(key=lambda m: (m[2], m[0] == JS))
    rec = Recorder()
    rec.feed(msgs)
    # The policy: on the 40 ms grid (integer ns), each step on the freshest joint state not after its
    # time; a grid point is skipped only when no joint state came since the previous one (a slow source).
    want = dedup([freshest(js_t, T0 + k * 40 * MS) for k in range(51)])
    n = len(rec.policy_stamps)
    assert rec.policy_stamps == want[:n] and n >= len(want) - 1
    if js_hz >= 100:
        assert n >= 50
    # Control ticks: on the 20 ms grid, each on the freshest state not after its time.
    grid = [freshest(js_t, T0 + k * 20 * MS) for k in range(101)]
    assert all(s in grid for s in rec.tick_stamps) and rec.tick_stamps == sorted(rec.tick_stamps)
    if js_hz >= 100:  # a source faster than the loop: every grid point gets its tick
        n = len(rec.tick_stamps)
        assert rec.tick_stamps == grid[:n] and n >= 99


def test_cube_outage_is_a_hold_not_a_clock_jump(base_msgs, caplog):
    """A 2.5 s cube-pose outage with joint states continuing: hold, say /cube_pose is stale, resume."""
    from lerobot_grasp.deploy import runner as runner_mod

    js_t = [T0 + k * 10 * MS for k in range(500)]  # 100 Hz, 5 s
    cube_t = [T0 + k * 33 * MS for k in range(152) if not (1000 * MS < k * 33 * MS < 3500 * MS)]
    msgs = [(JS, at(base_msgs[JS][1], t), t + MS) for t in js_t]
    msgs += [(CUBE, at(base_msgs[CUBE][1], t), t + MS) for t in cube_t]
    msgs.sort(key=lambda m: (m[2], m[0] == JS))
    rec = Recorder()
    cut = next(i for i, m in enumerate(msgs) if m[2] > T0 + 2_500 * MS)
    with caplog.at_level(logging.INFO):
        held = rec.feed(msgs[:cut])
        status_line = getattr(runner_mod, "status_line", lambda *a, **k: "")
        line = status_line(rec.runner, 50.0, [], now_ns=T0 + 2_500 * MS)
        steps_in_outage = rec.runner.stats.policy_steps
        n_js = len(rec.runner.adapter.sync.buffers["joint_states"])
        rec.feed(msgs[cut:])
    assert "clock jump" not in caplog.text.lower()
    assert not rec.runner.stats.errors
    assert held > 0
    assert "stale /cube_pose" in line, line
    assert n_js == rec.runner.adapter.sync.BUFFER  # the joint-state buffer was kept
    assert rec.resets == 1  # no controller restart
    assert rec.runner.stats.policy_steps > steps_in_outage + 30  # it resumed after the outage


def test_backwards_clock_jump_keeps_the_revealing_message(base_msgs, caplog):
    jump = T0 - 10_000 * MS
    first = [T0 + k * 20 * MS for k in range(25)]
    second = [jump + k * 20 * MS for k in range(25)]

    def msgs(ts):  # the host clock stepped back too (receive times follow the stamps)
        out = []
        for t in ts:  # the cube pose first: it reveals the jump
            out += [(CUBE, at(base_msgs[CUBE][1], t), t + MS), (JS, at(base_msgs[JS][1], t), t + MS + 1)]
        return out

    rec = Recorder()
    with caplog.at_level(logging.ERROR):
        rec.feed(msgs(first) + msgs(second))
    assert "clock jump on /cube_pose" in caplog.text
    assert rec.resets == 2
    # The new episode starts on the first joint state after the jump, with the revealing pose.
    i = rec.policy_stamps.index(jump)
    assert min(rec.policy_stamps[:i]) == T0 and min(rec.policy_stamps[i:]) == jump
    # A joint state revealing the jump is kept too: it is the newest trigger after the reset.
    runner = rec.runner
    assert runner.push([(JS, at(base_msgs[JS][1], jump - 5_000 * MS), jump - 5_000 * MS)])  # a trigger
    assert runner.adapter.latest_trigger().stamp_ns == jump - 5_000 * MS


def _robot_clock_msgs(base_msgs, js_t, behind_ns, delay=lambda t: 2 * MS):
    """Messages stamped on a robot clock ``behind_ns`` behind the receive clock, delivered after ``delay``."""
    msgs = []
    for t in js_t:
        recv = t + behind_ns + delay(t)
        msgs += [(CUBE, at(base_msgs[CUBE][1], t), recv - 1), (JS, at(base_msgs[JS][1], t), recv)]
    return sorted(msgs, key=lambda m: m[2])


@pytest.mark.parametrize("behind_s", [0.3, 5.0, -7.0])
def test_a_robot_clock_offset_does_not_stop_the_runner(base_msgs, behind_s):
    """Two PCs without PTP: the robot's stamps sit a constant offset from the runner's clock.  The
    watchdog measures age on the receive clock, so the runner acts on every policy step."""
    js_t = [T0 + k * 10 * MS for k in range(200)]  # 100 Hz, 2 s
    rec = Recorder()
    held = rec.feed(_robot_clock_msgs(base_msgs, js_t, round(behind_s * 1e9)))
    assert held == 0 and not rec.runner.stats.errors
    assert rec.runner.stats.policy_steps >= 49


def test_late_delivery_is_stale_under_a_clock_offset(base_msgs):
    """Robot clock 5 s behind; joint states stamped 1.0-1.3 s arrive together 300 ms late (a network
    stall): those are not acted on, the runner holds, then resumes on timely states."""
    js_t = [T0 + k * 10 * MS for k in range(200)]
    stall = (T0 + 1_000 * MS, T0 + 1_300 * MS)

    def delay(t):
        return (stall[1] - t + 2 * MS) if stall[0] <= t < stall[1] else 2 * MS

    rec = Recorder()
    held = rec.feed(_robot_clock_msgs(base_msgs, js_t, 5_000 * MS, delay))
    late = [s for s in rec.policy_stamps if stall[0] < s < stall[1] - 100 * MS]  # older than the 0.1 s watchdog on arrival
    assert held > 0 and not late, late
    assert max(rec.policy_stamps) >= T0 + 1_900 * MS  # acting again after the stall


def test_robot_only_clock_jump_back_resumes_at_once(base_msgs, caplog):
    """The robot PC's clock steps back 3 s (NTP) while the runner's does not: one clock-jump report,
    a new episode, and the very next joint state is acted on (its age is measured afresh)."""
    first = [T0 + k * 10 * MS for k in range(100)]
    second = [T0 - 2_000 * MS + k * 10 * MS for k in range(100)]  # stamps 3 s behind where they were
    # the receive clock runs on: the second block arrives after the first
    msgs = _robot_clock_msgs(base_msgs, first, 0) + [
        (topic, m, recv + 3_000 * MS) for topic, m, recv in _robot_clock_msgs(base_msgs, second, 0)]
    rec = Recorder()
    with caplog.at_level(logging.ERROR):
        held = rec.feed(msgs)
    assert caplog.text.lower().count("clock jump") == 1
    assert rec.resets == 2 and held == 0
    assert second[0] in rec.policy_stamps and max(rec.policy_stamps) >= second[-5]


class LiveSource:
    """A polling source of wall-clock-stamped messages built by ``make(t_ns)``."""

    def __init__(self, make, period_s=0.01):
        self.make, self.period = make, period_s

    def poll(self, timeout):
        time.sleep(min(timeout, self.period))
        t = time.time_ns()
        return [(topic, msg, t) for topic, msg in self.make(t)]


class NullSink:
    def send(self, messages, stamp_ns):
        pass


def _nan_js(msg):
    msg.position = [float("nan")] + list(msg.position[1:])
    return msg


def _renamed_js(msg):
    msg.name = ["j1"] + list(msg.name[1:])
    return msg


def _other_frame(msg):
    msg.header.frame_id = "camera_optical"
    return msg


@pytest.mark.parametrize("bad_topic,spoil,reason", [
    (JS, _nan_js, "is NaN or inf"),
    (JS, _renamed_js, "not in the message"),
    (CUBE, _other_frame, "static_transforms.camera_optical"),
])
def test_bad_content_reason_in_the_live_status_line(base_msgs, bad_topic, spoil, reason):
    def make(t):
        out = []
        for topic in (CUBE, JS):
            m = at(base_msgs[topic][1], t)
            out.append((topic, spoil(m) if topic == bad_topic else m))
        return out

    runner = DeployRunner(LoadedPolicy(lambda s, e: np.zeros(5), FEATS, 5, "ee_delta_pos_yaw", 25.0, "zero"),
                          AdapterConfig(), rate_hz=50.0)
    lines = []
    run_live(runner, LiveSource(make), NullSink(), duration_s=0.7, status_every_s=0.3, on_status=lines.append)
    runner.close()
    assert lines and all(reason in line for line in lines), lines


def _write_independent(path, base_msgs, spoil_js=None, n=20):
    """A recording written by the ``mcap`` + ``mcap-ros2-support`` writer (not ours)."""
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        schemas = {topic: w.register_msgdef(rtype, msgdef(rtype)) for topic, (rtype, _) in base_msgs.items()}
        for k in range(n):
            t = T0 + k * 40 * MS
            for topic in (CUBE, JS):
                m = at(base_msgs[topic][1], t)
                if topic == JS and spoil_js:
                    m = spoil_js(m)
                w.write_message(topic, schemas[topic], to_dict(m), log_time=t, publish_time=t)
        w.finish()


def test_replay_without_any_observation_exits_nonzero(base_msgs, tmp_path):
    from test_deploy_export import POLICY

    rec = tmp_path / "bad.mcap"
    _write_independent(rec, base_msgs, spoil_js=_renamed_js)
    out = tmp_path / "cmds.mcap"
    r = subprocess.run([sys.executable, "-m", "lerobot_grasp.scripts.deploy", f"--policy.path={POLICY}",
                        f"--source=mcap:{rec}", f"--dry_run_out={out}"], capture_output=True, text=True, timeout=300)
    assert r.returncode != 0
    err = [line for line in r.stderr.splitlines() if "error:" in line]
    assert len(err) == 1 and "not in the message" in err[0] and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert not out.exists()
