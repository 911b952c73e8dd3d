"""The one log limiter: the first line at once, then one per interval, whatever the flood."""

from __future__ import annotations

import logging

import pytest

from shared.faults import MARK, Faults
from shared.log_limit import LogLimit


class Clock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


def test_first_line_at_once_then_one_per_interval() -> None:
    clock = Clock()
    limit = LogLimit(5.0, clock)
    seen = []
    for step in range(200):  # a message every 0.1 s for 20 s
        clock.now_s = 100.0 + step * 0.1
        if limit.ready():
            seen.append(round(clock.now_s - 100.0, 6))
    assert seen == [0.0, 5.0, 10.0, 15.0]
    assert limit.held == 199 - 150  # lines after the one at 15 s


def test_a_flood_of_failing_messages_logs_once_and_counts_all(
        caplog: pytest.LogCaptureFixture) -> None:
    faults = Faults("toy", interval_s=60.0)
    with caplog.at_level(logging.ERROR, logger="zencomp.faults"):
        for n in range(1000):
            with faults.guard("message %d", n):
                raise ValueError(n)
    assert faults.errors == 1000
    assert [r.getMessage().count(MARK) for r in caplog.records] == [1]


def test_a_library_s_flood_of_lines_is_one_line_per_kind_per_interval() -> None:
    """The Foxglove SDK logs a line per bad subscription: held to one per kind of line."""
    from shared.log_limit import ThrottledLogs

    clock, lines = Clock(), []
    handler = logging.Handler()
    handler.emit = lambda record: lines.append(record.getMessage())
    handler.addFilter(ThrottledLogs("foxglove", 5.0, clock))
    sdk, ours = logging.getLogger("foxglove.websocket.test"), logging.getLogger("zencomp.x")
    for logger in (sdk, ours):
        logger.addHandler(handler)
        logger.propagate = False
    try:
        for n in range(5000):  # one 100 KB subscribe message: a line per channel id
            sdk.error("Client 127.0.0.1:%d attempted to subscribe to unknown channel: %d",
                      52000 + n % 7, n)
        sdk.error("Client 127.0.0.1:1 sent invalid JSON")
        ours.warning("a line of our own %d", 1)
        ours.warning("a line of our own %d", 2)  # not the library's: never held
        clock.now_s += 5.0
        sdk.error("Client 127.0.0.1:9 attempted to subscribe to unknown channel: 1")
    finally:
        for logger in (sdk, ours):
            logger.removeHandler(handler)
            logger.propagate = True
    assert lines == ["Client 127.0.0.1:52000 attempted to subscribe to unknown channel: 0",
                     "Client 127.0.0.1:1 sent invalid JSON", "a line of our own 1",
                     "a line of our own 2",
                     "Client 127.0.0.1:9 attempted to subscribe to unknown channel: 1 (4999 "
                     "like it held back)"]
