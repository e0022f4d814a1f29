"""Where ROS 2 messages come from: one interface for recordings, live DDS and rclpy.

* :class:`RecordingSource` -- ``.mcap`` (salvaging reader, :mod:`mcap_io`), rosbag2 folders and
  ``.db3`` files (rosbags, Jazzy typestore for bags without definitions).  ``messages()`` yields
  ``(topic, msg, log_time_ns)`` in recorded order.
* :class:`DdsSource` -- live ROS 2 over DDS with the ``cyclonedds`` package, no ROS install:
  ``rt/<topic>``, ``pkg::msg::dds_::Name_`` types, ROS QoS profiles, ``ROS_DOMAIN_ID``.
  ``poll(timeout_s)`` returns what arrived; ``health()`` names topics with no publisher or with
  incompatible QoS.
* :class:`RclpySource` -- through ``rclpy`` when a ROS 2 install is sourced.

Every source yields decoded messages read by attribute, what the adapter consumes.
"""

from __future__ import annotations

import logging
import os
import time
from collections import deque
from pathlib import Path

from lerobot_grasp.deploy.config import AdapterConfig, AdapterError, TopicConfig
from lerobot_grasp.deploy.mcap_io import ReadReport, RecordingError, iter_mcap
from lerobot_grasp.deploy.ros2_types import dds_topic_name, dds_type, normalize_type_name

log = logging.getLogger(__name__)

#: A loopback-only Cyclone DDS configuration (rehearsals and tests: no traffic leaves the host).
LOOPBACK_URI = (
    "<CycloneDDS><Domain><General><Interfaces><NetworkInterface name=\"lo\"/></Interfaces>"
    "<AllowMulticast>false</AllowMulticast></General><Discovery><ParticipantIndex>auto</ParticipantIndex>"
    "<Peers><Peer Address=\"127.0.0.1\"/></Peers></Discovery></Domain></CycloneDDS>"
)


def parse_source(spec: str) -> tuple[str, str | None]:
    """``mcap:FILE`` | ``bag:PATH`` | ``dds`` | ``rclpy`` -> (kind, path)."""
    kind, _, arg = spec.partition(":")
    if kind in ("mcap", "bag"):
        if not arg:
            raise ValueError(f"--source={spec}: give the file, e.g. --source=mcap:run.mcap")
        return kind, arg
    if kind in ("dds", "rclpy") and not arg:
        return kind, None
    raise ValueError(f"--source must be mcap:FILE, bag:PATH (.db3 or bag folder), dds or rclpy; got {spec!r}")


# ----------------------------------------------------------------------------- recordings


class RecordingSource:
    def __init__(self, path: str | Path, topics: set[str] | None = None, strict: bool = False) -> None:
        self.path = Path(path)
        self.topics = topics
        self.strict = strict
        self.report = ReadReport(str(self.path))
        if not self.path.exists():
            raise FileNotFoundError(f"recording {self.path} does not exist")

    def messages(self):
        if self.path.is_file() and self.path.suffix == ".mcap":
            for topic, _type, t, msg in iter_mcap(self.path, self.topics, self.report, self.strict):
                yield topic, msg, t
            return
        yield from self._rosbags()

    def _rosbags(self):
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        try:
            reader = AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
            reader.open()
        except Exception as exc:  # noqa: BLE001 - rosbags raises its own error types
            raise RecordingError(f"{self.path}: cannot open as a ROS 2 bag ({type(exc).__name__}: {exc})") from exc
        try:
            conns = [c for c in reader.connections if self.topics is None or c.topic in self.topics]
            for conn, t, raw in reader.messages(connections=conns):
                try:
                    msg = reader.deserialize(raw, conn.msgtype)
                except Exception:  # noqa: BLE001
                    self.report.undecodable[conn.topic] = self.report.undecodable.get(conn.topic, 0) + 1
                    if self.strict:
                        raise RecordingError(f"{self.path}: undecodable message on {conn.topic}")
                    continue
                self.report.messages += 1
                yield conn.topic, msg, t
        finally:
            reader.close()

    def topic_types(self) -> dict[str, str]:
        """topic -> type, from a quick scan (used to report missing topics)."""
        out = {}
        if self.path.suffix == ".mcap":
            for topic, rtype, _t, _m in iter_mcap(self.path, None, ReadReport(str(self.path)), self.strict):
                out.setdefault(topic, rtype)
            return out
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        with AnyReader([self.path], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            return {c.topic: c.msgtype for c in reader.connections}


def check_recording_topics(cfg: AdapterConfig, available: dict[str, str]) -> None:
    """Every topic the adapter reads must be in the recording, with the configured type."""
    problems = []
    for part, tc in cfg.input_topics().items():
        if tc.topic not in available:
            problems.append(f"{part}: topic {tc.topic} is not in the recording")
        elif normalize_type_name(available[tc.topic]) != tc.type:
            problems.append(f"{part}: {tc.topic} has type {available[tc.topic]}, the config says {tc.type}")
    if problems:
        raise AdapterError(
            "recording does not match the adapter config:\n  " + "\n  ".join(problems)
            + f"\n  topics in the recording: {sorted(available)}"
        )


# ----------------------------------------------------------------------------- DDS


def ros_qos(profile: str, ros_type: str | None = None):
    """ROS 2 QoS profiles as Cyclone DDS QoS; with ``ros_type``, the type hash Iron+ nodes announce."""
    from cyclonedds.qos import Policy, Qos

    if profile == "sensor_data":
        policies = [Policy.Reliability.BestEffort, Policy.History.KeepLast(5), Policy.Durability.Volatile]
    elif profile == "best_effort":
        policies = [Policy.Reliability.BestEffort, Policy.History.KeepLast(10), Policy.Durability.Volatile]
    elif profile == "transient_local":
        policies = [Policy.Reliability.Reliable(0), Policy.History.KeepLast(10), Policy.Durability.TransientLocal]
    else:
        policies = [Policy.Reliability.Reliable(0), Policy.History.KeepLast(10), Policy.Durability.Volatile]
    if ros_type is not None:
        from lerobot_grasp.deploy.ros2_types import typestore

        try:
            rihs = typestore().hash_rihs01(normalize_type_name(ros_type))
            policies.append(Policy.Userdata(f"typehash={rihs};".encode()))
        except Exception:  # noqa: BLE001 - a type rosbags does not know: no hash, still matches
            pass
    return Qos(*policies)


def interface_uri(interface: str) -> str:
    """A Cyclone DDS configuration on one network interface (a name such as ``eth0`` or an address)."""
    attr = "address" if interface.replace(".", "").isdigit() or ":" in interface else "name"
    return (f"<CycloneDDS><Domain><General><Interfaces><NetworkInterface {attr}=\"{interface}\"/></Interfaces>"
            "</General></Domain></CycloneDDS>")


def _udp_sockets() -> dict[int, tuple[str, int]]:
    """fd -> (address, port) of this process's IPv4/IPv6 UDP sockets."""
    import socket

    out = {}
    for name in os.listdir("/proc/self/fd"):
        fd = int(name)
        try:
            if not os.readlink(f"/proc/self/fd/{name}").startswith("socket:"):
                continue
            s = socket.socket(fileno=os.dup(fd))
        except OSError:
            continue
        try:
            if s.type == socket.SOCK_DGRAM and s.family in (socket.AF_INET, socket.AF_INET6):
                out[fd] = s.getsockname()[:2]
        except OSError:
            pass
        finally:
            s.close()  # closes the duplicate only
    return out


def _loopback_only_filter():
    """A classic BPF socket filter keeping only datagrams addressed to 127.0.0.0/8."""
    import ctypes

    class SockFilter(ctypes.Structure):
        _fields_ = [("code", ctypes.c_uint16), ("jt", ctypes.c_uint8), ("jf", ctypes.c_uint8), ("k", ctypes.c_uint32)]

    class SockFprog(ctypes.Structure):
        _fields_ = [("len", ctypes.c_uint16), ("filter", ctypes.POINTER(SockFilter))]

    skf_net_off = (1 << 32) - 0x100000  # SKF_NET_OFF: offsets from the IP header
    prog = (SockFilter * 5)(
        SockFilter(0x20, 0, 0, skf_net_off + 16),  # ld [ip dst]
        SockFilter(0x54, 0, 0, 0xFF000000),  # and #0xff000000
        SockFilter(0x15, 1, 0, 0x7F000000),  # jeq #127.0.0.0 -> accept
        SockFilter(0x06, 0, 0, 0),  # ret #0 (drop)
        SockFilter(0x06, 0, 0, 0xFFFFFFFF),  # ret #-1 (accept)
    )
    return prog, SockFprog(len(prog), prog)


def restrict_to_loopback(fds) -> None:
    """Cyclone DDS binds its receive sockets to 0.0.0.0 whatever the interface setting: pin each
    to ``lo`` (SO_BINDTODEVICE, where allowed) and drop every datagram not addressed to 127/8."""
    import ctypes
    import socket

    prog, fprog = _loopback_only_filter()
    for fd in fds:
        s = socket.socket(fileno=os.dup(fd))
        try:
            if s.family != socket.AF_INET:  # IPv6 sockets: nothing reaches them on a v4 loopback config
                continue
            s.setsockopt(socket.SOL_SOCKET, 26, bytes(ctypes.string_at(ctypes.addressof(fprog), ctypes.sizeof(fprog))))  # SO_ATTACH_FILTER
            try:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_BINDTODEVICE, b"lo")
            except OSError:  # unprivileged on an old kernel: the address filter alone holds
                pass
        finally:
            s.close()
    del prog


def participant(domain_id: int | None = None, loopback: bool = False, interface: str | None = None):
    """A DDS participant on ``domain_id`` (default ``$ROS_DOMAIN_ID`` or 0).

    ``loopback``: 127.0.0.1 only -- Cyclone's receive sockets (bound to 0.0.0.0) are restricted to
    traffic addressed to 127/8 on ``lo``.  ``interface``: that one network interface (name or address).
    Otherwise ``$CYCLONEDDS_URI`` (or Cyclone's default: the "best" interface) applies."""
    from cyclonedds.domain import DomainParticipant

    if loopback and interface:
        raise ValueError("--loopback=true and --dds_interface are exclusive: loopback means 127.0.0.1 only")
    if interface and not (interface.replace(".", "").isdigit() or ":" in interface):
        import socket

        names = [n for _i, n in socket.if_nameindex()]
        if interface not in names:
            raise ValueError(f"--dds_interface={interface}: no such network interface here (have: {', '.join(names)})")
    uri = LOOPBACK_URI if loopback else interface_uri(interface) if interface else None
    if uri is not None:
        if os.environ.get("CYCLONEDDS_URI", uri) != uri:
            log.warning("CYCLONEDDS_URI is overridden by %s", "--loopback=true" if loopback else f"--dds_interface={interface}")
        os.environ["CYCLONEDDS_URI"] = uri
    if domain_id is None:
        domain_id = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    before = set(_udp_sockets()) if loopback else set()
    try:
        dp = DomainParticipant(domain_id)
    except Exception as exc:  # noqa: BLE001 - cyclonedds.core.DDSException: bad config or address
        where = f"--dds_interface={interface}" if interface else "CYCLONEDDS_URI" if uri is None else "the loopback config"
        raise ValueError(f"cannot start DDS on domain {domain_id} with {where} ({exc}): check the interface "
                         "name/address (`ip addr`) and ROS_DOMAIN_ID (0-232)") from None
    if loopback:
        restrict_to_loopback(fd for fd, (addr, _port) in _udp_sockets().items()
                             if fd not in before and not addr.startswith("127."))
    return dp


def is_valid_sample(msg) -> bool:
    """False for Cyclone's data-less samples (``InvalidSample``: a writer left or disposed)."""
    info = getattr(msg, "sample_info", None)
    return info is None or bool(info.valid_data)


def describe_dds(dp, loopback: bool = False, interface: str | None = None) -> str:
    """Where a participant accepts traffic, for the startup log."""
    where = ("loopback only (127.0.0.1 on lo)" if loopback else f"interface {interface}" if interface
             else "CYCLONEDDS_URI" if os.environ.get("CYCLONEDDS_URI") else "Cyclone's default interface")
    return f"DDS domain {dp.get_domain_id()} (ROS_DOMAIN_ID), {where}"


_TOPICS: dict[tuple[int, str], object] = {}


def dds_topic(dp, ros_topic: str, ros_type: str):
    from cyclonedds.topic import Topic

    key = (id(dp), ros_topic)
    if key not in _TOPICS:
        _TOPICS[key] = Topic(dp, dds_topic_name(ros_topic), dds_type(ros_type))
    return _TOPICS[key]


class DdsSource:
    """Subscribes to the adapter's topics over DDS."""

    def __init__(self, cfg: AdapterConfig, dp=None, loopback: bool = False, extra: dict[str, TopicConfig] | None = None,
                 interface: str | None = None) -> None:
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet
        from cyclonedds.sub import DataReader

        self.dp = dp or participant(cfg.domain_id, loopback, interface)
        self.readers: dict[str, tuple[TopicConfig, object]] = {}
        self.waitset = WaitSet(self.dp)
        self._conds = []
        self.left: set[str] = set()  # topics whose every publisher left (reported once, until data returns)
        topics = {tc.topic: tc for tc in cfg.input_topics().values()}
        topics.update({tc.topic: tc for tc in (extra or {}).values()})
        for topic, tc in topics.items():
            r = DataReader(self.dp, dds_topic(self.dp, topic, tc.type), qos=ros_qos(tc.qos, tc.type))
            cond = ReadCondition(r, SampleState.Any | ViewState.Any | InstanceState.Any)
            self.waitset.attach(cond)
            self._conds.append(cond)
            self.readers[topic] = (tc, r)

    def poll(self, timeout_s: float) -> list[tuple[str, object, int]]:
        """Wait up to ``timeout_s`` for data; return every sample that arrived (topic, msg, recv_ns)."""
        self.waitset.wait(int(max(timeout_s, 0) * 1e9))
        out = []
        now = time.time_ns()
        for topic, (_tc, r) in self.readers.items():
            for msg in r.take(N=64):
                # A publisher leaving (or disposing) arrives as a data-less sample (cyclonedds
                # ``InvalidSample``, ``valid_data`` false): a state change, never a message.
                if not is_valid_sample(msg):
                    if topic not in self.left and r.get_subscription_matched_status().current_count == 0:
                        self.left.add(topic)
                        log.warning("%s: the publisher left (no writer on domain %d): holding until it returns",
                                    topic, self.dp.get_domain_id())
                    continue
                if topic in self.left:
                    self.left.discard(topic)
                    log.info("%s: a publisher is back, data flows again", topic)
                out.append((topic, msg, now))
        return out

    def health(self) -> list[str]:
        """Problems a user must fix: topics with incompatible QoS or no publisher."""
        problems = []
        for topic, (tc, r) in self.readers.items():
            inc = r.get_requested_incompatible_qos_status()
            if inc.total_count > 0:
                problems.append(
                    f"{topic}: QoS mismatch with {inc.total_count} publisher(s) (policy id {inc.last_policy_id}; "
                    f"11 = reliability, 2 = durability): this reader asks {tc.qos!r}; a best-effort publisher "
                    "needs qos: sensor_data (or best_effort) in the adapter config"
                )
            elif r.get_subscription_matched_status().current_count == 0:
                problems.append(f"{topic}: no publisher (type {tc.type}, DDS topic {dds_topic_name(topic)}, domain {self.dp.get_domain_id()})")
        return problems

    def close(self) -> None:
        for c in self._conds:
            self.waitset.detach(c)
        self.readers.clear()


def wait_for_topics(source: DdsSource, timeout_s: float) -> None:
    """Block until every reader has a matched publisher; raise naming what is missing."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        problems = source.health()
        if not problems:
            return
        if any("QoS mismatch" in p for p in problems):
            break
        time.sleep(0.05)
    problems = source.health()
    if problems:
        raise AdapterError("live topics are not usable after %.1f s:\n  " % timeout_s + "\n  ".join(problems))


# ----------------------------------------------------------------------------- rclpy


def _require_rclpy():
    try:
        import rclpy  # noqa: F401
    except ImportError as exc:
        raise RuntimeError(
            "--source=rclpy needs a sourced ROS 2 install (Jazzy or Kilted for Python 3.12: "
            "`source /opt/ros/jazzy/setup.bash`); rclpy is not pip-installable. Without ROS, "
            "use --source=dds (Cyclone DDS, same topics and QoS)."
        ) from exc
    return rclpy


def _ros_msg_class(ros_type: str):
    import importlib

    pkg, _, name = normalize_type_name(ros_type).split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


class RclpySource:
    """The adapter's topics through rclpy (a sourced ROS 2 install)."""

    def __init__(self, cfg: AdapterConfig, node_name: str = "lerobot_grasp_deploy") -> None:
        rclpy = _require_rclpy()
        from rclpy.qos import qos_profile_sensor_data, QoSProfile, ReliabilityPolicy, DurabilityPolicy

        if not rclpy.ok():
            rclpy.init()
        self.rclpy = rclpy
        self.node = rclpy.create_node(node_name)
        self.queue: deque = deque()
        self.topics = sorted({tc.topic for tc in cfg.input_topics().values()})
        profiles = {
            "sensor_data": qos_profile_sensor_data,
            "best_effort": QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT),
            "transient_local": QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL),
        }
        for tc in {tc.topic: tc for tc in cfg.input_topics().values()}.values():
            self.node.create_subscription(
                _ros_msg_class(tc.type), tc.topic,
                lambda msg, topic=tc.topic: self.queue.append((topic, msg, time.time_ns())),
                profiles.get(tc.qos, QoSProfile(depth=10)),
            )

    def poll(self, timeout_s: float):
        self.rclpy.spin_once(self.node, timeout_sec=timeout_s)
        out = list(self.queue)
        self.queue.clear()
        return out

    def health(self) -> list[str]:
        """Topics with no publisher (rclpy reports QoS mismatches in its own log)."""
        return [f"{topic}: no publisher" for topic in self.topics if self.node.count_publishers(topic) == 0]

    def close(self) -> None:
        self.node.destroy_node()
