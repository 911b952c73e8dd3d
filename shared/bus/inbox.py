"""Receiving one key: samples decoded on arrival, valid messages handed to the loop.

The subscriber callback runs on Zenoh's thread: it decodes, counts and queues, and
never calls Zenoh or blocks. The service loop takes the messages (:meth:`Inbox.poll`)
and says, at a limited rate, what was dropped and why.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Iterator
from typing import Generic, TypeVar

import zenoh

from shared.log_limit import LogLimit
from shared.messages import Message, MessageError
from shared.wire import MAX_PAYLOAD_BYTES

log = logging.getLogger(__name__)
M = TypeVar("M", bound=Message)


class Inbox(Generic[M]):
    """Received messages of one type, decoded as they arrive, taken in the caller's loop.

    The subscriber callback decodes each payload (no Zenoh calls, no blocking) and
    keeps only valid messages, so a flood of garbage never displaces a real value:
    ``latest=True`` keeps just the newest valid message (right for state topics),
    otherwise up to ``capacity`` queue up and the oldest are dropped when the loop
    falls behind. Drops, malformed and oversized samples are counted; the loop warns
    about them at a limited rate. Several inboxes may share one ``wake`` event so a
    loop can wait on all of them.
    """

    def __init__(self, session: zenoh.Session, key: str, message: type[M],
                 latest: bool = True, capacity: int = 256,
                 wake: threading.Event | None = None) -> None:
        self.key = key
        self.message = message
        self.received = 0
        self.malformed = 0
        self.overflowed = 0
        self.oversized = 0  # payloads above MAX_PAYLOAD_BYTES
        self.errors = 0     # payloads whose decoding raised something else (a bug)
        self._reported = {"malformed": 0, "overflow": 0, "errors": 0}
        self._last_problem: dict[str, str] = {}
        self._queue: deque[M] = deque(maxlen=1 if latest else capacity)
        self._latest = latest
        self._ready = wake or threading.Event()
        self._log = {kind: LogLimit() for kind in self._reported}  # per kind of problem
        self._sub = session.declare_subscriber(key, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if len(sample.payload) > MAX_PAYLOAD_BYTES:  # dropped unread, never decoded
            self.oversized += 1
            return
        self.received += 1
        try:
            msg = self.message.from_bytes(sample.payload.to_bytes())
        except MessageError as exc:
            self.malformed += 1
            self._last_problem["malformed"] = f"{sample.key_expr}: {exc}"
            return
        except Exception as exc:  # noqa: BLE001 - a decoder bug must not stop the subscriber
            self.errors += 1
            self._last_problem["errors"] = f"{sample.key_expr}: {type(exc).__name__}: {exc}"
            return
        if len(self._queue) == self._queue.maxlen and not self._latest:
            self.overflowed += 1
        self._queue.append(msg)
        self._ready.set()

    def _report(self) -> None:
        """Warn (at a limited rate) about what the callback counted since the last warning."""
        counts = {"malformed": self.malformed, "overflow": self.overflowed,
                  "errors": self.errors}
        for kind, count in counts.items():
            if count == self._reported[kind] or not self._log[kind].ready():
                continue
            self._reported[kind] = count
            if kind == "overflow":
                log.warning("%s: this loop falls behind; %d samples dropped so far "
                            "(queue of %d)", self.key, count, self._queue.maxlen)
            elif kind == "malformed":
                log.warning("dropped malformed samples on %s (%d so far), the latest: %s",
                            self.key, count, self._last_problem.get(kind, "?"))
            else:
                log.error("decoding a sample on %s failed unexpectedly (%d so far): %s",
                          self.key, count, self._last_problem.get(kind, "?"))

    def poll(self) -> M | None:
        """The next valid message, or None when nothing is waiting."""
        self._report()
        try:
            return self._queue.popleft()
        except IndexError:
            return None

    def drain(self) -> Iterator[M]:
        """Every valid message waiting now, oldest first."""
        while (msg := self.poll()) is not None:
            yield msg

    def recv(self, timeout_s: float) -> M | None:
        """Wait up to ``timeout_s`` for the next valid message."""
        deadline = time.monotonic() + timeout_s
        while True:
            self._ready.clear()
            msg = self.poll()
            remaining = deadline - time.monotonic()
            if msg is not None or remaining <= 0:
                return msg
            self._ready.wait(remaining)

    def close(self) -> None:
        self._sub.undeclare()
