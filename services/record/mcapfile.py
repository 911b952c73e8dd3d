"""MCAP files of zencomp runs: write raw payloads per key, read them back, summarise.

One channel per key (``robot/r0/sim/pose``, ...), message encoding ``msgpack``, each
with its message's JSON Schema. Log time is when the payload was received (or the sim
time, for lock-step trials), publish time is the message's own sim time ``t``. The
writer finishes a chunk at least every ``flush_interval_s`` of log time, so a recorder
killed mid-run leaves a file readable up to its last finished chunk.
"""

from __future__ import annotations

import json
import logging
import struct
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap.writer import CompressionType, Writer

from services.record.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, schema_bytes
from shared import keys
from shared.foxglove_view import JsonFields
from shared.messages import Clock, Message, MessageError

log = logging.getLogger(__name__)
METADATA_NAME = "zencomp"
NS_PER_S = 1_000_000_000


def library_versions() -> dict[str, str]:
    """Versions worth keeping with a recording."""
    return {f"version.{name}": version(name)
            for name in ("zencomp", "eclipse-zenoh", "pybullet", "numpy", "mcap")}


class Recorder:
    """Writes validated payloads to one MCAP file; malformed ones are counted, not written."""

    def __init__(self, path: Path, metadata: dict[str, str], flush_interval_s: float = 1.0,
                 chunk_size: int = 512 * 1024, foxglove: Any = None,
                 ros2: tuple[Any, str] | None = None) -> None:
        """``foxglove``: a :class:`shared.foxglove_view.FoxgloveView` to also write
        Foxglove's schemas beside the raw channels (``/<key>``, ``/tf``, ``/world``).
        ``ros2``: ``(world or None, namespace)`` to write, instead of the raw channels,
        the ROS 2 bridge's topics in ROS 2's own profile (:mod:`services.record.ros2file`)."""
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = self.path.open("wb")
        self._writer = Writer(self._file, chunk_size=chunk_size,
                              compression=CompressionType.ZSTD)
        self._ros2 = None
        if ros2 is not None:
            from services.record.ros2file import PROFILE, Ros2Channels
            self._ros2 = Ros2Channels(self._writer, *ros2)
        self._writer.start(profile=PROFILE if ros2 is not None else "",
                           library=f"zencomp {version('zencomp')}")
        self._writer.add_metadata(METADATA_NAME, {**library_versions(), **metadata})
        self._schemas: dict[type[Message], int] = {}
        self._channels: dict[str, int] = {}
        self._flush_ns = int(flush_interval_s * NS_PER_S) if flush_interval_s else 0
        self._last_flush_ns: int | None = None
        self.written: Counter[str] = Counter()
        self.malformed: Counter[str] = Counter()
        self.unknown: Counter[str] = Counter()  # keys outside the key table
        self.closed = False
        self._foxglove = foxglove
        self._fox_schemas: dict[str, int] = {}
        self._fox_channels: dict[str, int] = {}
        self.heard_world = ""  # the world named on sim/clock, for a file made without --world

    def _channel(self, key: str, message: type[Message]) -> int:
        if key not in self._channels:
            if message not in self._schemas:
                self._schemas[message] = self._writer.register_schema(
                    f"zencomp.{message.__name__}", SCHEMA_ENCODING, schema_bytes(message))
            self._channels[key] = self._writer.register_channel(
                key, MESSAGE_ENCODING, self._schemas[message])
        return self._channels[key]

    def add(self, key: str, payload: bytes, log_time_ns: int) -> bool:
        """Write one payload as received; False (and counted) if it is not a valid message."""
        topic = keys.topic_for_key(key)
        if topic is None:
            self.unknown[key] += 1
            return False
        try:
            msg = topic.message.from_bytes(payload)
        except MessageError:
            self.malformed[key] += 1
            return False
        self.add_message(key, msg, payload, log_time_ns)
        return True

    def add_message(self, key: str, msg: Message, payload: bytes, log_time_ns: int,
                    seq: int | None = None) -> None:
        """Write a message known to be valid, with ``payload`` its wire form (no decoding)."""
        if self._ros2 is not None:
            self._ros2.write(keys.topic_for_key(key), msg, log_time_ns)
            self.written[key] += 1
            return
        self._writer.add_message(self._channel(key, type(msg)), log_time=log_time_ns,
                                 data=payload, publish_time=round(msg.t * NS_PER_S),
                                 sequence=(msg.seq if seq is None else seq) & 0xFFFFFFFF)
        self.written[key] += 1
        if not self.heard_world and isinstance(msg, Clock) and msg.world:
            self.heard_world = msg.world
        if self._foxglove is not None:
            if self._last_flush_ns is None:
                self._write_foxglove(self._foxglove.static(msg.t), log_time_ns)
            self._write_foxglove(self._foxglove.convert(key, msg), log_time_ns)
        if self._last_flush_ns is None:
            self._last_flush_ns = log_time_ns
        elif self._flush_ns and log_time_ns - self._last_flush_ns >= self._flush_ns:
            self._writer.flush()
            self._last_flush_ns = log_time_ns

    def _write_foxglove(self, outputs: list[tuple[str, Any]], log_time_ns: int) -> None:
        """Foxglove messages: protobuf with the SDK's schemas, or JSON maps named by type."""
        for topic, out in outputs:
            if topic not in self._fox_channels:
                if isinstance(out, JsonFields):
                    name, encoding, schema_data = out.type_name, "jsonschema", out.schema_json()
                    message_encoding = "json"
                else:
                    schema = type(out).get_schema()
                    name, encoding, schema_data = schema.name, schema.encoding, schema.data
                    message_encoding = schema.encoding
                if name not in self._fox_schemas:
                    self._fox_schemas[name] = self._writer.register_schema(name, encoding,
                                                                           schema_data)
                self._fox_channels[topic] = self._writer.register_channel(
                    topic, message_encoding, self._fox_schemas[name])
            data = (json.dumps(out.fields, separators=(",", ":")).encode()
                    if isinstance(out, JsonFields) else out.encode())
            self._writer.add_message(self._fox_channels[topic], log_time=log_time_ns,
                                     data=data, publish_time=log_time_ns)

    def close(self) -> None:
        """Write the counts, the index and the footer; the file is complete after this."""
        if self.closed:
            return
        self.closed = True
        self._writer.add_metadata(f"{METADATA_NAME}.counts", {
            "written": str(sum(self.written.values())),
            "malformed": str(sum(self.malformed.values())),
            "unknown": str(sum(self.unknown.values()))})
        if self.heard_world:
            self._writer.add_metadata(f"{METADATA_NAME}.heard", {"world": self.heard_world})
        self._writer.finish()
        self._file.close()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


class TrialRecording:
    """A lock-step trial's sink: every routed message, its log time its sim time.

    Nothing in the file depends on the wall clock, so the same trial gives the same file.
    """

    def __init__(self, recorder: Recorder, robot_id: str = keys.DEFAULT_ROBOT_ID) -> None:
        self.recorder = recorder
        self.robot_id = robot_id
        self._seq: Counter[str] = Counter()

    def __call__(self, topic: keys.Topic, msg: Message) -> None:
        key = topic.key(self.robot_id)
        self._seq[key] += 1
        seq = self._seq[key]
        self.recorder.add_message(key, msg, msg.to_bytes(seq=seq), round(msg.t * NS_PER_S), seq)


@dataclass(frozen=True)
class Record:
    """One recorded payload."""

    key: str
    log_time_ns: int
    publish_time_ns: int
    payload: bytes


def read_records(path: Path) -> Iterator[Record]:
    """Every raw payload in file order (the order received); a cut-off file up to its cut.

    Foxglove channels written beside the raw ones are left out.
    """
    with Path(path).open("rb") as f:
        try:
            for _, channel, message in NonSeekingReader(f).iter_messages(
                    log_time_order=False):
                if channel.message_encoding != MESSAGE_ENCODING:
                    continue
                yield Record(channel.topic, message.log_time, message.publish_time,
                             message.data)
        except (McapError, struct.error, EOFError) as exc:
            log.warning("%s ends early (%s): read up to its last whole chunk", path,
                        type(exc).__name__)


def read_metadata(path: Path) -> dict[str, dict[str, str]]:
    """The file's metadata records by name (empty for a file without its index)."""
    with Path(path).open("rb") as f:
        try:
            return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
        except (McapError, struct.error, EOFError):
            return {}


def is_complete(path: Path) -> bool:
    """True if the file was closed properly (it has its summary and footer)."""
    with Path(path).open("rb") as f:
        try:
            return make_reader(f).get_summary() is not None
        except (McapError, struct.error, EOFError):
            return False


def summarise(path: Path) -> dict:
    """Keys, counts, rates and time span of a recording, like ``ros2 bag info``."""
    counts: Counter[str] = Counter()
    first: dict[str, int] = {}
    last: dict[str, int] = {}
    size = 0
    for rec in read_records(path):
        counts[rec.key] += 1
        first.setdefault(rec.key, rec.log_time_ns)
        last[rec.key] = rec.log_time_ns
        size += len(rec.payload)
    start = min(first.values(), default=0)
    end = max(last.values(), default=0)
    per_key = {}
    for key in sorted(counts):
        span_s = (last[key] - first[key]) / NS_PER_S
        per_key[key] = {"count": counts[key],
                        "rate_hz": round((counts[key] - 1) / span_s, 2) if span_s > 0 else 0.0}
    return {"path": str(path), "complete": is_complete(path), "messages": sum(counts.values()),
            "payload_bytes": size, "duration_s": round((end - start) / NS_PER_S, 3),
            "start_ns": start, "end_ns": end, "keys": per_key,
            "metadata": read_metadata(path)}
