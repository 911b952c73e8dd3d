"""At most one log line per interval: a flood of bad input must not flood the log.

Every warning that hostile or broken input can trigger (a message whose handling raised,
malformed samples, two simulators at once, refused web requests) goes through one
:class:`LogLimit`; the counts it reports still include every occurrence.
"""

from __future__ import annotations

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
