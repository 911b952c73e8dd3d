"""The live evaluator's checkpoint: every message its trial has taken, on disk.

A trial's state is a pure function of the messages it was fed, so the checkpoint is
that stream, appended as it goes and flushed a few times a second beside the results
(``<out>/.inflight/<name>-<robot>.journal``). An evaluator that was killed or paused
and restarted replays it and carries on with the same trial
(:meth:`~shared.roles.evaluator.EvaluatorNode.take_up`); it loses at most the last
flush period, which its result counts as time not evaluated.

A record is a key leaf and a wire payload, each after its length (1 and 4 bytes, big
endian); an empty leaf with the payload ``written`` says the trial's partial result was
written on a stop. A torn last record (a kill in the middle of a write) is ignored.
"""

from __future__ import annotations

import logging
import os
import struct
import time
from pathlib import Path
from typing import BinaryIO

from shared import messages as m
from shared.keys import Topic
from shared.results import write_bytes_atomic
from shared.roles.evaluator import Checkpoint
from shared.wire import MessageError

log = logging.getLogger(__name__)
FLUSH_PERIOD_S = 0.25  # wall seconds between flushes: a kill loses at most this much
WRITTEN = b"written"
LEAF, SIZE = struct.Struct(">B"), struct.Struct(">I")


def _record(leaf: str, payload: bytes) -> bytes:
    name = leaf.encode()
    return LEAF.pack(len(name)) + name + SIZE.pack(len(payload)) + payload


def _records(data: bytes):
    """(leaf, payload) pairs up to the first torn one."""
    at = 0
    while at + LEAF.size <= len(data):
        (n,) = LEAF.unpack_from(data, at)
        size_at = at + LEAF.size + n
        if size_at + SIZE.size > len(data):
            return
        (size,) = SIZE.unpack_from(data, size_at)
        end = size_at + SIZE.size + size
        if end > len(data):
            return
        yield data[at + LEAF.size:size_at].decode(errors="replace"), data[end - size:end]
        at = end


def journal_path(out: Path, name: str, robot: str) -> Path:
    return out / ".inflight" / f"{name}-{robot}.journal"


class TrialJournal:
    """Appends one trial's messages; :meth:`end` removes it when the trial is over."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file: BinaryIO | None = None
        self._flushed_s = 0.0
        self._broken = False

    def append(self, topic: Topic, msg: m.Message) -> None:
        self._write(_record(topic.leaf, msg.to_bytes()))
        now = time.monotonic()
        if self._file is not None and now - self._flushed_s >= FLUSH_PERIOD_S:
            self._flushed_s = now
            self._guard(self._file.flush)

    def mark_written(self) -> None:
        """The trial's partial result is written: a restart resumes it, never rewrites it."""
        self._write(_record("", WRITTEN))
        if self._file is not None:
            self._guard(self._file.flush)

    def restart_with(self, checkpoint: Checkpoint | None) -> None:
        """After a restart: go on from the resumed ``checkpoint`` (rewritten without its
        stop mark, atomically), or from nothing."""
        self.close()
        if checkpoint is None:
            self.path.unlink(missing_ok=True)
            return
        packed = b"".join(_record(topic.leaf, msg.to_bytes()) for topic, msg in checkpoint.fed)
        self._guard(lambda: write_bytes_atomic(self.path, packed))

    def end(self) -> None:
        """The trial is over (its result written whole, or as invalid): no checkpoint."""
        self.close()
        self.path.unlink(missing_ok=True)

    def close(self) -> None:
        if self._file is not None:
            self._guard(self._file.close)
            self._file = None

    def _write(self, record: bytes) -> None:
        if self._broken:
            return
        if self._file is None:
            self._guard(self._open)
        if self._file is not None:
            self._guard(lambda: self._file.write(record))

    def _open(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o600)
        self._file = os.fdopen(fd, "ab")

    def _guard(self, act) -> None:
        """A checkpoint that cannot be written costs the resume, never the trial."""
        try:
            act()
        except OSError as exc:
            log.error("cannot write the trial's checkpoint %s (%s): a restart will not "
                      "resume this trial", self.path, exc.strerror or exc)
            self._broken, self._file = True, None


def read_checkpoint(path: Path, inputs: tuple[Topic, ...]) -> Checkpoint | None:
    """The trial a journal holds, or None if there is none; bad records are skipped."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    except OSError as exc:
        log.error("cannot read the trial's checkpoint %s (%s)", path, exc.strerror or exc)
        return None
    by_leaf = {topic.leaf: topic for topic in inputs}
    checkpoint, skipped = Checkpoint(fed=[]), 0
    for leaf, payload in _records(data):
        if leaf == "" and payload == WRITTEN:
            checkpoint.written = True
            continue
        topic = by_leaf.get(leaf)
        try:
            checkpoint.fed.append((topic, topic.message.from_bytes(payload)))
        except (AttributeError, MessageError):
            skipped += 1
    if skipped:
        log.warning("%s: %d record(s) of the checkpoint unreadable, skipped", path, skipped)
    return checkpoint
