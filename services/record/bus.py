"""The Zenoh side of recording and replay: subscribe into a file, publish a file back."""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import zenoh

from services.record.mcapfile import NS_PER_S, Recorder, read_records
from shared import keys
from shared.bus import Bus, ZenohOptions, open_session
from shared.bus.service import StatusBeat
from shared.config import ConfigError
from shared.faults import Faults
from shared.keys import DEFAULT_ROBOT_ID, status_topic
from shared.wire import MAX_PAYLOAD_BYTES

DRAIN_S = 0.5  # time given to queued messages before the replay's session closes
log = logging.getLogger(__name__)
BACKLOG_MAX = 200_000  # samples waiting for the writer before the oldest are dropped


class _Samples:
    """Receives samples on Zenoh's threads; the recording loop takes them in order."""

    def __init__(self, skip_key: str = "") -> None:
        self.queue: deque[tuple[str, bytes, int]] = deque(maxlen=BACKLOG_MAX)
        self.ready = threading.Event()
        self.oversized = 0
        self.overflowed = 0
        self.received = 0
        self.skip_key = skip_key  # the recorder's own status: not part of what it records
        self.faults = Faults("record")

    def on_sample(self, sample: zenoh.Sample) -> None:
        now_ns = time.time_ns()
        if self.skip_key and str(sample.key_expr) == self.skip_key:
            return
        if len(sample.payload) > MAX_PAYLOAD_BYTES:
            self.oversized += 1
            return
        if len(self.queue) == BACKLOG_MAX:
            self.overflowed += 1
        self.queue.append((str(sample.key_expr), sample.payload.to_bytes(), now_ns))
        self.ready.set()

    def drain(self, recorder: Recorder) -> None:
        while self.queue:
            key, payload, log_ns = self.queue.popleft()
            self.received += 1
            with self.faults.guard("a sample on %s", key):
                recorder.add(key, payload, log_ns)


def record_bus(options: ZenohOptions, key_exprs: Sequence[str], recorder: Recorder,
               stop: threading.Event, duration_s: float = 0.0,
               robot: str = DEFAULT_ROBOT_ID) -> _Samples:
    """Write what arrives on ``key_exprs`` until ``stop`` (or ``duration_s`` of wall time).

    The recorder holds the liveliness token ``zencomp/alive/<robot>/record`` and reports
    ``robot/<robot>/record/status`` like every service (and does not record it).
    """
    status = status_topic("record")
    samples = _Samples(skip_key=status.key(robot))
    with open_session(options, stop) as session:
        bus, beat = Bus(session, robot), StatusBeat("record")
        token = bus.declare_alive("record")
        subs = [session.declare_subscriber(k, samples.on_sample) for k in key_exprs]
        log.info("recording %s to %s", ", ".join(key_exprs), recorder.path)
        end = time.monotonic() + duration_s if duration_s > 0 else float("inf")
        while not stop.is_set() and time.monotonic() < end:
            samples.ready.wait(min(0.2, max(0.0, end - time.monotonic())))
            samples.ready.clear()
            samples.drain(recorder)
            beat.maybe_publish(bus, received=samples.received,
                               malformed=sum(recorder.malformed.values()),
                               errors=samples.faults.errors, oversized=samples.oversized,
                               dropped=samples.overflowed)
        for sub in subs:
            sub.undeclare()
        token.undeclare()
    samples.drain(recorder)
    return samples


@dataclass(frozen=True)
class Remap:
    """``FROM=TO``: keys equal to FROM or under ``FROM/`` move to TO."""

    source: str
    target: str

    @classmethod
    def parse(cls, text: str) -> Remap:
        source, sep, target = text.partition("=")
        if not sep or not source.strip("/") or not target.strip("/"):
            raise ConfigError(f"--remap {text!r}: write FROM=TO, a key prefix on each side")
        return cls(source.rstrip("/"), target.rstrip("/"))

    def apply(self, key: str) -> str:
        if key == self.source or key.startswith(self.source + "/"):
            return self.target + key[len(self.source):]
        return key


@dataclass(frozen=True)
class ReplayConfig:
    """How a recording is played back."""

    speed: float = 1.0          # 0: as fast as possible
    loop: bool = False
    key_exprs: tuple[str, ...] = ()  # empty: every key
    remaps: tuple[Remap, ...] = ()

    def __post_init__(self) -> None:
        if not self.speed >= 0:
            raise ConfigError(f"--speed {self.speed}: use 0 (as fast as possible) or more")
        for expr in self.key_exprs:
            try:
                zenoh.KeyExpr(expr)
            except zenoh.ZError as exc:
                raise ConfigError(f"-k {expr!r} is not a key expression: {exc}") from exc


def replay_bus(options: ZenohOptions, path: Path, config: ReplayConfig,
               stop: threading.Event) -> int:
    """Publish the recorded payloads in order, paced by their log times; returns the count."""
    filters = [zenoh.KeyExpr(e) for e in config.key_exprs]
    sent = 0
    with open_session(options, stop) as session:
        # per recorded key, worked out once: its publisher (remapped), or None if filtered out
        publishers: dict[str, zenoh.Publisher | None] = {}
        # a replay token on each robot it plays back, so a view can say it is not live
        tokens: dict[str, zenoh.LivelinessToken] = {}

        def publisher_for(recorded: str) -> zenoh.Publisher | None:
            if filters and not any(f.intersects(zenoh.KeyExpr(recorded)) for f in filters):
                return None
            key = recorded
            for remap in config.remaps:
                key = remap.apply(key)
            # a recording is played back whole: wait for room rather than drop (at speed 0
            # the default, drop under congestion, lost about one message in 2,000)
            robot = keys.robot_of(key)
            if robot is not None and robot not in tokens:
                tokens[robot] = Bus(session, robot).declare_alive("replay")
            return session.declare_publisher(key,
                                             congestion_control=zenoh.CongestionControl.BLOCK)

        while not stop.is_set():
            first_ns = wall0 = None
            for rec in read_records(path):
                if rec.key not in publishers:
                    publishers[rec.key] = publisher_for(rec.key)
                pub = publishers[rec.key]
                if pub is None:
                    continue
                if config.speed > 0:
                    if first_ns is None:
                        first_ns, wall0 = rec.log_time_ns, time.monotonic()
                    due = wall0 + (rec.log_time_ns - first_ns) / NS_PER_S / config.speed
                    if stop.wait(due - time.monotonic()):
                        break
                elif stop.is_set():
                    break
                pub.put(rec.payload)
                sent += 1
            if not config.loop:
                break
        # a session that closes drops what its transport still queues: at speed 0 the
        # last few hundred messages are often still on their way, so let them go first
        if sent:
            stop.wait(DRAIN_S)
        for pub in publishers.values():
            if pub is not None:
                pub.undeclare()
        for token in tokens.values():
            token.undeclare()
    return sent
