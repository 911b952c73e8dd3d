"""Who points ``<results>/latest``: the stack whose trial started first and still runs.

Several stacks (other ports or robot ids) may write into one results folder. Each has a
link of its own, ``latest-<stack>`` (:func:`~shared.results.stack_key`, e.g.
``latest-r0-7447``), always pointed at its newest result. The shared ``latest`` is
claimed by a trial when it begins, if no other stack's running trial holds it, and
that trial's result points it; a result written while another stack's trial holds it
leaves ``latest`` alone. A claim whose evaluator is gone (its process ended on this
machine, or no heartbeat for :data:`STALE_S`) holds nothing.
"""

from __future__ import annotations

import logging
import os
import socket
import time
from pathlib import Path

log = logging.getLogger("zencomp.evaluator")
STALE_S = 30.0  # wall seconds without a heartbeat after which a claim is taken as gone
BEAT_S = 5.0  # wall seconds between a holder's heartbeats


class LatestClaim:
    """One stack's claim on ``<out>/latest`` (a file ``.inflight/latest.owner``)."""

    def __init__(self, out: Path, stack: str) -> None:
        self.path = out / ".inflight" / "latest.owner"
        self.stack = stack
        self.me = f"{stack} {os.getpid()} {socket.gethostname()}"
        self.held = self.tried = False
        self._beat_s = 0.0

    def begin(self) -> None:
        """The trial began (called on each message it takes; acts once per trial)."""
        if self.tried:
            if self.held and time.monotonic() - self._beat_s >= BEAT_S:
                self._beat()
            return
        self.tried = True
        holder = self.holder()
        if holder is not None:
            log.info("results/latest is held by the running trial of stack %s; this "
                     "trial's result goes to latest-%s", holder, self.stack)
            return
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_name(f".latest.owner.tmp{os.getpid()}")
            tmp.write_text(self.me + "\n")
            os.replace(tmp, self.path)
            self.held = True
            self._beat_s = time.monotonic()
        except OSError as exc:  # costs the claim, never the trial
            log.warning("cannot claim %s (%s)", self.path, exc.strerror or exc)

    def may_point(self) -> bool:
        """Whether this stack's result may point ``latest`` now."""
        return self.held or self.holder() is None

    def end(self) -> None:
        """The trial's result is written: give the claim up; the next trial claims anew."""
        if self.held and self._read() == self.me:
            self.path.unlink(missing_ok=True)
        self.held = self.tried = False

    def holder(self) -> str | None:
        """The stack of another evaluator whose running trial holds ``latest``, if any."""
        text = self._read()
        if not text or text == self.me:
            return None
        stack, pid, host = (text.split() + ["", "", ""])[:3]
        try:
            age = time.time() - self.path.stat().st_mtime
        except OSError:
            return None
        if age > STALE_S or stack == self.stack or host == socket.gethostname() \
                and not _alive(pid):
            return None  # gone, or an earlier evaluator of this stack
        return stack

    def _read(self) -> str:
        try:
            return self.path.read_text().strip()
        except OSError:
            return ""

    def _beat(self) -> None:
        self._beat_s = time.monotonic()
        if self._read() != self.me:  # taken over as stale meanwhile: the claim is lost
            self.held = False
            return
        try:
            os.utime(self.path)
        except OSError:
            self.held = False


def _alive(pid: str) -> bool:
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, ValueError):
        return pid.isdigit()  # another user's process is alive; a bad pid is not
    return True
