"""MCAP files of ROS 2 messages: an atomic writer and a reader that salvages damaged recordings.

Writing: messages are the IDL structs of :mod:`ros2_types` (their CDR is what a ROS 2 node sends),
with ROS 2 ``.msg`` schemas, so ``ros2 bag``, Foxglove, rosbags and mcap_ros2 read the files.  The
file appears only when complete (temp file + rename).

Reading (:func:`iter_mcap`): a linear scan, chunk by chunk, each chunk's CRC checked.  A chunk
that fails (CRC mismatch, decompression error, bad record) is skipped and reported; a file cut
short (no footer, record running past the end) yields what precedes the cut, and the report
says so.  ``strict=True`` refuses any damage instead.  Not an MCAP file at all: a clear error.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_grasp.deploy.ros2_types import msgdef, normalize_type_name


class RecordingError(ValueError):
    """A recording that cannot be read (or, in strict mode, one with damage)."""


class RosMcapWriter:
    """``with RosMcapWriter(path) as w: w.write(topic, ros_type, msg, log_time_ns)``."""

    def __init__(self, path: str | Path) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.name}.tmp{os.getpid()}")
        self._f = open(self._tmp, "wb")
        self._w = Writer(self._f, compression=CompressionType.ZSTD, chunk_size=256 * 1024)
        self._w.start(profile="ros2", library="lerobot_grasp")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.count = 0

    def write(self, topic: str, ros_type: str, msg, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        ros_type = normalize_type_name(ros_type)
        sid = self._schemas.get(ros_type)
        if sid is None:
            sid = self._w.register_schema(ros_type, "ros2msg", msgdef(ros_type).encode())
            self._schemas[ros_type] = sid
        cid = self._channels.get(topic)
        if cid is None:
            cid = self._w.register_channel(topic, "cdr", sid)
            self._channels[topic] = cid
        data = msg if isinstance(msg, (bytes, bytearray)) else msg.serialize()
        self._w.add_message(cid, log_time=int(log_time_ns), publish_time=int(publish_time_ns or log_time_ns), data=data, sequence=self.count)
        self.count += 1

    def close(self) -> None:
        if self._f.closed:
            return
        self._w.finish()
        self._f.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        if not self._f.closed:
            self._f.close()
        self._tmp.unlink(missing_ok=True)

    def __enter__(self) -> "RosMcapWriter":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


@dataclass
class ReadReport:
    """What a read recovered and what it had to skip."""

    path: str
    messages: int = 0
    chunks_ok: int = 0
    chunks_skipped: list[str] = field(default_factory=list)
    truncated: str | None = None
    undecodable: dict[str, int] = field(default_factory=dict)

    @property
    def damaged(self) -> bool:
        return bool(self.chunks_skipped or self.truncated or self.undecodable)

    def summary(self) -> str:
        if not self.damaged:
            return f"{self.path}: {self.messages} messages, intact"
        parts = [f"{self.path}: DAMAGED, salvaged {self.messages} messages"]
        if self.chunks_skipped:
            parts.append(f"skipped {len(self.chunks_skipped)} bad chunk(s) ({'; '.join(self.chunks_skipped[:3])})")
        if self.truncated:
            parts.append(f"file cut short: {self.truncated}")
        if self.undecodable:
            parts.append(f"undecodable messages per topic: {self.undecodable}")
        return "; ".join(parts)


def iter_mcap(
    path: str | Path, topics: set[str] | None = None, report: ReadReport | None = None, strict: bool = False
) -> Iterator[tuple[str, str, int, object]]:
    """Yield ``(topic, ros_type, log_time_ns, decoded message)`` in file order."""
    from mcap.exceptions import InvalidMagic, McapError
    from mcap.records import Channel, Chunk, Footer, Message, Schema
    from mcap.stream_reader import StreamReader, breakup_chunk
    from mcap_ros2.decoder import DecoderFactory

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"recording {path} does not exist")
    if path.stat().st_size == 0:
        raise RecordingError(f"{path} is empty (0 bytes): not a recording; the recorder wrote nothing, record again")
    report = report if report is not None else ReadReport(str(path))
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    factory = DecoderFactory()
    decoders: dict[int, object] = {}

    def damage(msg: str) -> None:
        if strict:
            raise RecordingError(f"{path}: {msg} (strict mode; rerun without it to salvage what is readable)")

    def handle(rec):
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Message):
            ch = channels.get(rec.channel_id)
            if ch is None or (topics is not None and ch.topic not in topics):
                return None
            dec = decoders.get(ch.id)
            if dec is None:
                schema = schemas.get(ch.schema_id)
                dec = factory.decoder_for(ch.message_encoding, schema)
                if dec is None:
                    raise RecordingError(
                        f"{path}: topic {ch.topic} has encoding {ch.message_encoding!r} / schema "
                        f"{getattr(schema, 'encoding', None)!r}; only CDR with ros2msg schemas is read here "
                        "(convert ros2idl bags with rosbags, or give the .db3/bag folder instead)"
                    )
                decoders[ch.id] = dec
            try:
                return ch.topic, schemas[ch.schema_id].name, rec.log_time, dec(rec.data)
            except Exception:  # noqa: BLE001 - a corrupt payload inside a valid chunk
                report.undecodable[ch.topic] = report.undecodable.get(ch.topic, 0) + 1
                damage(f"undecodable message on {ch.topic}")
        return None

    with open(path, "rb") as f:
        reader = StreamReader(f, emit_chunks=True, validate_crcs=False, record_size_limit=1 << 30)
        records = reader.records
        chunk_no = 0
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except InvalidMagic as exc:
                if chunk_no == 0 and report.messages == 0:
                    # ``from None``: the CLI prints the innermost cause, which would drop the path and the hint
                    raise RecordingError(_not_mcap(path, exc)) from None
                report.truncated = f"bad data after {report.messages} messages ({exc})"
                damage(report.truncated)
                break
            except (McapError, struct.error, EOFError, ValueError, MemoryError) as exc:
                report.truncated = f"no readable record after {report.messages} messages ({type(exc).__name__}: {exc})"
                damage(report.truncated)
                break
            if isinstance(rec, Chunk):
                chunk_no += 1
                try:
                    inner = breakup_chunk(rec, validate_crc=True)
                except Exception as exc:  # noqa: BLE001 - CRCValidationError is a ValueError, zstd raises its own
                    report.chunks_skipped.append(f"chunk {chunk_no} at log time {rec.message_start_time}: {type(exc).__name__}")
                    damage(f"chunk {chunk_no} is corrupt ({type(exc).__name__}: {exc})")
                    continue
                report.chunks_ok += 1
                for r in inner:
                    out = handle(r)
                    if out is not None:
                        report.messages += 1
                        yield out
            elif isinstance(rec, Footer):
                break
            else:
                out = handle(rec)
                if out is not None:
                    report.messages += 1
                    yield out


def _not_mcap(path: Path, exc: BaseException) -> str:
    """The message for a file that is not MCAP, naming what it is where that is recognisable."""
    with open(path, "rb") as f:
        head = f.read(16)
    if head.startswith(b"SQLite format 3"):
        return (f"{path} is a rosbag2 SQLite (.db3) file, not MCAP: rename it to .db3 "
                "(or give its bag folder) and convert that")
    if head.startswith(b"#ROSBAG"):
        return f"{path} is a ROS 1 bag, not a ROS 2 MCAP file: rename it to .bag, or convert it with rosbags-convert"
    return f"{path} is not an MCAP file ({exc}); give an .mcap recording, a rosbag2 bag folder or its .db3 file"
