"""One bad message costs one message: exceptions while handling it are counted, not fatal.

Every loop that handles messages from outside (a served node, the viewer, the
Foxglove bridge, the recorder, teleop, the joystick bridge) wraps each message in
:meth:`Faults.guard`. An exception there is still a bug: it is counted as
``errors`` in the service's status and logged with its traceback (at most one
traceback per ``interval_s``), and the loop goes on with the next message.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager

from shared.log_limit import LOG_INTERVAL_S, LogLimit

log = logging.getLogger("zencomp.faults")
MARK = "handling one message failed"  # what every such log line says (tests look for it)


class Faults:
    """Counts the messages whose handling raised; logs their tracebacks at a limited rate."""

    def __init__(self, where: str, interval_s: float = LOG_INTERVAL_S,
                 passes: tuple[type[BaseException], ...] = ()) -> None:
        """``passes``: exception types that are not a message's fault and propagate."""
        self.where, self.interval_s, self.passes = where, interval_s, passes
        self.errors = 0
        self._log = LogLimit(interval_s)

    @contextmanager
    def guard(self, what: str, *args: object) -> Iterator[None]:
        """Run one message's handling; an exception is counted and logged, then dropped.

        ``what % args`` names the message in the log, formatted only if it is needed
        (this runs once per message).
        """
        try:
            yield
        except self.passes:
            raise
        except Exception:
            self.errors += 1
            if self._log.ready():
                log.error("%s: %s (%s; %d so far); it is dropped and the service goes on",
                          self.where, MARK, what % args, self.errors, exc_info=True)
