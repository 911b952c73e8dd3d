"""At most one log line per interval: a flood of bad input must not flood the log.

Every warning that hostile or broken input can trigger (a message whose handling raised,
malformed samples, two simulators at once, refused web requests) goes through one
:class:`LogLimit`; the counts it reports still include every occurrence. A library that
logs a line per bad client message itself (the Foxglove SDK) is held to the same rule by
:class:`ThrottledLogs`, per kind of line.
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Callable

LOG_INTERVAL_S = 5.0


class LogLimit:
    """Says whether a line may be logged now: the first time, then once per ``interval_s``."""

    def __init__(self, interval_s: float = LOG_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.interval_s, self.clock = interval_s, clock
        self._last_s = -float("inf")
        self.held = 0  # lines held back since the last one logged

    def ready(self) -> bool:
        now = self.clock()
        if now - self._last_s >= self.interval_s:
            self._last_s, self.held = now, 0
            return True
        self.held += 1
        return False


KINDS_MAX = 256  # kinds of line told apart; beyond them every new kind shares one limit


class ThrottledLogs(logging.Filter):
    """Lets through, of the records of loggers under ``prefix``, the first of each kind
    (its text with every number written ``#``) and then one per interval, saying how many
    like it were held back."""

    def __init__(self, prefix: str, interval_s: float = LOG_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic) -> None:
        super().__init__()
        self.prefix, self.interval_s, self.clock = prefix, interval_s, clock
        self.limits: dict[str, LogLimit] = {}
        self.held = 0  # every record held back, of every kind

    def filter(self, record: logging.LogRecord) -> bool:
        if record.name != self.prefix and not record.name.startswith(self.prefix + "."):
            return True
        kind = re.sub(r"\d+", "#", record.getMessage()[:300])
        if kind not in self.limits and len(self.limits) >= KINDS_MAX:
            kind = "(other)"
        limit = self.limits.setdefault(kind, LogLimit(self.interval_s, self.clock))
        held = limit.held
        if limit.ready():
            if held:
                record.msg, record.args = f"{record.getMessage()} ({held} like it held back)", ()
            return True
        self.held += 1
        return False

    @classmethod
    def install(cls, prefix: str) -> ThrottledLogs:
        """One filter on every handler of the root logger (where records end up)."""
        throttle = cls(prefix)
        for handler in logging.getLogger().handlers:
            handler.addFilter(throttle)
        return throttle
