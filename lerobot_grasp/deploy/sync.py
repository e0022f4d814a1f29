"""Per-topic message buffers and their synchronisation on the ``joint_states`` clock.

An observation is built at the stamp ``t`` of a ``joint_states`` message (the trigger).  Each
other topic contributes its message closest to ``t`` within ``sync.slop_s``; failing that, its
latest message older than ``t`` provided ``t - stamp <= max_age_s`` (a slower sensor is held).  A
topic with no such message is *stale*: no observation (the runner's watchdog holds the robot).
Stamps are ``header.stamp``; a zero stamp falls back to the receive time.  A stamp going back (or
far forward) is a clock jump: the buffers are cleared and :class:`ClockJumpError` says so.  Far
forward means the stamp advanced more than ``max_clock_jump_s`` beyond what the receive clock
advanced since the topic's previous message: a topic that was silent (an outage) and resumes with
stamps that kept pace with the receive clock is not a clock jump, it was stale meanwhile.

Ages ("is this joint state fresh enough to act on?") are on the receive clock: the robot's stamp
clock may sit any constant offset from the runner's (two PCs without PTP/chrony).  The offset is
the floor of ``receive - stamp`` over the joint states (the least transport delay seen), allowed to
rise by ``OFFSET_DRIFT`` (crystal drift) between messages; a message delivered late shows as old,
a constant offset does not.  A clock jump resets it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Any

from lerobot_grasp.deploy.config import AdapterConfig, ClockJumpError
from lerobot_grasp.deploy.ros2_types import stamp_to_ns


@dataclass
class Stamped:
    stamp_ns: int
    recv_ns: int
    msg: Any


def msg_stamp(msg, recv_ns: int) -> int:
    """``header.stamp`` in ns, or the receive time for a message without (or with a zero) stamp."""
    header = getattr(msg, "header", None)
    if header is None:
        return recv_ns
    ns = stamp_to_ns(header.stamp)
    return ns if ns != 0 else recv_ns


#: How fast the offset floor may rise [s per s]: 1 ms/s, ~20x the drift of two unsynchronised
#: PC clocks; a transport delay growing faster than this shows as staleness.
OFFSET_DRIFT = 1e-3


class TopicSync:
    """Buffers of the observation parts of ``cfg`` (``cfg.input_topics()``); :meth:`match` picks one message per part."""

    BUFFER = 50

    def __init__(self, cfg: AdapterConfig) -> None:
        self.cfg = cfg
        self.topics = cfg.input_topics()
        self.by_topic: dict[str, list[str]] = {}
        for part, tc in self.topics.items():
            self.by_topic.setdefault(tc.topic, []).append(part)
        self.buffers: dict[str, deque] = {part: deque(maxlen=self.BUFFER) for part in self.topics}
        self.last_stamp: dict[str, int] = {}
        self.last_recv: dict[str, int] = {}
        self.counts = {part: 0 for part in self.topics}
        #: receive clock - stamp clock [ns] (floor estimate; None before the first joint state).
        self.offset_ns: int | None = None
        self._offset_recv = 0

    def local_ns(self, stamp_ns: int) -> int:
        """A robot stamp on the receive clock."""
        return stamp_ns + (self.offset_ns or 0)

    def age_ns(self, stamp_ns: int, now_ns: int) -> int:
        """How old a robot-stamped message is at receive-clock time ``now_ns``."""
        return now_ns - self.local_ns(stamp_ns)

    def _track_offset(self, stamp: int, recv_ns: int) -> None:
        d = recv_ns - stamp
        if self.offset_ns is None:
            self.offset_ns = d
        else:
            self.offset_ns = min(self.offset_ns + round(OFFSET_DRIFT * max(0, recv_ns - self._offset_recv)), d)
        self._offset_recv = recv_ns

    def push(self, topic: str, msg: Any, recv_ns: int) -> None:
        """Add one decoded message (any source: rosbags, mcap_ros2, cyclonedds)."""
        for part in self.by_topic.get(topic, ()):
            if self.topics[part].type == "tf2_msgs/msg/TFMessage":
                msg = self._tf_edge(msg)
                if msg is None:  # a TF message without the configured edge
                    continue
            stamp = msg_stamp(msg, recv_ns)
            last = self.last_stamp.get(part)
            if last is not None:
                back_ns = last - stamp
                # forward: beyond the receive clock's own advance (an outage advances both)
                fwd_ns = (stamp - last) - max(0, recv_ns - self.last_recv.get(part, recv_ns))
                back, fwd = back_ns / 1e9, (stamp - last) / 1e9
                if back_ns > round(self.cfg.clock_tolerance_s * 1e9) or fwd_ns > round(self.cfg.max_clock_jump_s * 1e9):
                    self.reset()
                    raise ClockJumpError(
                        f"clock jump on {topic}: stamp went {'back' if back > 0 else 'forward'} by "
                        f"{max(back, fwd):.3f} s (tolerance {self.cfg.clock_tolerance_s} s back, "
                        f"{self.cfg.max_clock_jump_s} s forward). Buffers were cleared; if the source "
                        "restarted or loops, this is expected once; otherwise check the robot's clock "
                        "(use_sim_time?)."
                    )
            self.last_stamp[part] = stamp
            self.last_recv[part] = recv_ns
            if part == "joint_states":
                self._track_offset(stamp, recv_ns)
            self.buffers[part].append(Stamped(stamp, recv_ns, msg))
            self.counts[part] += 1

    def reset(self) -> None:
        for b in self.buffers.values():
            b.clear()
        self.last_stamp.clear()
        self.last_recv.clear()
        self.offset_ns = None

    def _tf_edge(self, msg):
        for tr in msg.transforms:
            if tr.header.frame_id.lstrip("/") == self.cfg.tf_parent.lstrip("/") and tr.child_frame_id.lstrip("/") == self.cfg.tf_child.lstrip("/"):
                return tr
        return None

    def latest_trigger(self) -> Stamped | None:
        b = self.buffers["joint_states"]
        return b[-1] if b else None

    def trigger_at(self, t_ns: int) -> Stamped | None:
        """The freshest ``joint_states`` message stamped at or before ``t_ns`` (None: none buffered)."""
        for s in reversed(self.buffers["joint_states"]):
            if s.stamp_ns <= t_ns:
                return s
        return None

    def match(self, part: str, t_ns: int) -> Stamped | None:
        """The message of ``part`` for an observation at ``t_ns`` (None: stale)."""
        buf = self.buffers[part]
        if not buf:
            return None
        slop = round(self.cfg.slop_s * 1e9)
        best = None
        for s in buf:
            d = abs(s.stamp_ns - t_ns)
            if d <= slop and (best is None or d < abs(best.stamp_ns - t_ns)):
                best = s
        if best is not None:
            return best
        older = [s for s in buf if s.stamp_ns <= t_ns]
        if older:
            s = max(older, key=lambda s: s.stamp_ns)
            if t_ns - s.stamp_ns <= round(self.topics[part].max_age_s * 1e9):
                return s
        return None

    def stale_topics(self, now_ns: int | None = None) -> list[str]:
        """Topics with no usable message for the latest joint state (or for ``now_ns``)."""
        trig = self.buffers["joint_states"]
        if not trig:
            return [self.topics["joint_states"].topic] + [tc.topic for p, tc in self.topics.items() if p != "joint_states" and not self.buffers[p]]
        t = trig[-1].stamp_ns
        out = []
        if now_ns is not None and self.age_ns(t, now_ns) > round(self.topics["joint_states"].max_age_s * 1e9):
            out.append(self.topics["joint_states"].topic)
        out += [tc.topic for p, tc in self.topics.items() if p != "joint_states" and self.match(p, t) is None]
        return out
