"""A node: what the lock-step loop and the service shell both drive.

A node declares the topics it receives, takes one message at a time and returns
the messages it produces. It never publishes by itself, so the same node runs
in-process (messages routed by the harness) or behind the bus (``serve``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Protocol

from shared.keys import Topic
from shared.log_limit import LogLimit
from shared.messages import Message
from shared.terminal import shown

Output = tuple[Topic, Message]
log = logging.getLogger(__name__)


class Node(Protocol):
    """One part of a running system, seen from whatever moves its messages."""

    name: str                    # service name: liveliness token, logs, timing
    inputs: tuple[Topic, ...]    # topics it receives; ties in time go in this order
    latest_only: bool            # True: only the newest message of each topic matters

    def receive(self, topic: Topic, msg: Message) -> list[Output]:
        """Take one message; return what to publish because of it."""
        ...

    @property
    def done(self) -> bool:
        """True once the node has nothing more to do (an evaluator whose trial ended)."""
        ...

    def close(self) -> None:
        """Release what the node holds (physics clients, files)."""
        ...


TIME_SLACK_S = 1e-9
TAKEOVER_S = 1.0     # sim seconds a new run must be heard alone before it counts as a restart
TAKEOVER_MIN = 5     # and with at least this many messages, none more than half that apart
LEAP_S = 0.25        # a message this far past the newest waits for the next to confirm it
PENDING_MAX = 4096   # messages of a would-be new run held meanwhile; older ones are dropped
Admitted = list[tuple[Topic, Message]]


class FollowsRun:
    """What a node that follows a simulator run with ``self.watch`` reports in its status:
    restarts taken up and messages set aside (none without a watch, in lock-step)."""

    watch: RunWatch | None

    @property
    def restarts(self) -> int:
        return 0 if self.watch is None else self.watch.restarts

    @property
    def foreign(self) -> int:
        """Messages never handed on (see :class:`RunWatch`)."""
        return 0 if self.watch is None else self.watch.set_aside


class RunWatch:
    """Which simulator run a node follows, judged from the simulator's own evidence.

    The first run heard is followed. A message of another run (a different ``run``
    identity, or, for messages without one such as commands, a sim time earlier than
    the followed run's) is set aside, never handed to the node. That other run takes
    over only as a restarted simulator would: its time starting again below the
    followed run's, then going on steadily (no gap over half of ``takeover_s``) for
    ``takeover_s`` of its own sim time and at least ``TAKEOVER_MIN`` messages, with no
    message of the followed run in between. If the
    followed run speaks meanwhile, two runs publish at once (a second simulator, a
    recording replayed onto the live keys): the other run's messages are dropped and
    counted as ``foreign``, the clash is counted and warned about, and the followed
    run stays. A message of the followed run (one that carries its ``run``) whose ``seq``
    does not go past the newest of its key was not sent by the simulator that sent that one:
    one publisher numbers each key's messages in order, so two streams of one run (a client
    copying the run's identity) are found at the first message that repeats or goes back.
    Such messages are counted (``doubled``) and the first is said (:attr:`doubled_reason`):
    a trial that saw one is not valid. What is handed on is still decided by time alone,
    so a forger cannot make the watch drop the simulator's own messages.
    A message of the followed run older than its newest is out of order (``stale``,
    dropped); one that leaps more than ``LEAP_S`` ahead is held until the
    next message shows whether time really went on from there (within ``takeover_s``
    of the leap). So no single foreign, malformed or mistimed message can end or cut a
    trial: one of another run costs nothing, and one of the followed run stamped up to
    ``LEAP_S`` ahead costs at most the messages of those ``LEAP_S`` seconds.
    """

    def __init__(self, takeover_s: float = TAKEOVER_S, pending_max: int = PENDING_MAX) -> None:
        self.takeover_s, self.pending_max = takeover_s, pending_max
        self.run: str | None = None
        self.last_t: float | None = None
        self.foreign = 0     # messages of another run or a stray leap, dropped
        self.stale = 0       # out-of-order messages of the followed run, dropped
        self.clashes = 0     # times another run was heard while the followed one spoke
        self.restarts = 0    # restarts recognised (each reset the node once)
        self.restarted = False  # whether the latest check recognised a restart
        self.reason: str | None = None  # why the latest restart was recognised
        self.doubled = 0     # messages of the followed run out of its per-key sequence (kept)
        self.doubled_reason: str | None = None  # the first of them in the followed run
        self._seqs: dict[str, int] = {}  # the followed run's newest seq per key
        self._pending: Admitted = []
        self._pending_run: str | None = None
        self._leap: tuple[Topic, Message] | None = None
        self._log = LogLimit()

    @property
    def set_aside(self) -> int:
        """Messages never handed on: another run's, out of order, or a stray leap."""
        return self.foreign + self.stale

    def follow(self, topic: Topic, msg: Message, reset: Callable[[], None]) -> Admitted:
        """:meth:`check`, calling ``reset`` first when it recognises a restart.

        The one way a live node follows a run: ``reset`` makes the node start afresh
        (a new controller, schedule, evaluator), then the new run's messages are handed on.
        """
        admitted = self.check(topic, msg)
        if self.restarted:
            self.restarts += 1
            reset()
        return admitted

    def admits_event(self, msg: Message) -> bool:
        """Whether an event that does not pace the watch (a contact) is of the followed run;
        one of another run is counted foreign."""
        if self.run is not None and getattr(msg, "run", None) != self.run:
            self.foreign += 1
            return False
        return True

    def check(self, topic: Topic, msg: Message) -> Admitted:
        """The messages to hand to the node now, oldest first (often just ``msg``, or none).

        After a recognised restart :attr:`restarted` is True and the list holds the new
        run's messages so far: the node resets first, then takes them.
        """
        self.restarted = False
        run = getattr(msg, "run", None)
        if self.last_t is None:
            self.run, self.last_t = run, msg.t
            self._seqs = {topic.leaf: msg.seq}
            return [(topic, msg)]
        if not self._ours(run, msg.t):
            return self._other(topic, msg, run)
        if run is not None:
            self._check_sequence(topic, msg)
        if msg.t < self.last_t - TIME_SLACK_S:
            self.stale += 1
            return []
        if self._pending:
            self._clash()
        leap = self._leap
        if leap is not None:  # the message after a leap decides whether it was real
            self._leap = None
            if leap[1].t - TIME_SLACK_S <= msg.t <= leap[1].t + self.takeover_s:
                self.last_t = msg.t  # time went on from the leap: it was real
                return [leap, (topic, msg)]
            self.foreign += 1  # the leap was a stray message; this one is judged afresh
        if msg.t > self.last_t + LEAP_S:
            self._leap = (topic, msg)
            return []
        self.last_t = msg.t
        return [(topic, msg)]

    def _other(self, topic: Topic, msg: Message, run: str | None) -> Admitted:
        """A message of another run: held as a would-be restart, or dropped."""
        if self._pending and run is not None and run != self._pending_run:
            self._clash()  # a third voice: the earlier one never took over
        if self._pending:
            gap = msg.t - self._pending[-1][1].t
            if gap < -TIME_SLACK_S:
                self.foreign += 1  # a simulator's time goes forward
                return []
            if gap > self.takeover_s / 2:  # no simulator is that quiet: start the chain again
                self.foreign += len(self._pending)
                self._pending = []
        if not self._pending:
            if msg.t >= self.last_t - TIME_SLACK_S:
                self.foreign += 1  # a restarted simulator's time starts again, below ours
                return []
            self._pending_run = run
        self._pending.append((topic, msg))
        if len(self._pending) > self.pending_max:
            del self._pending[0]
            self.foreign += 1
        if len(self._pending) < TAKEOVER_MIN or \
                msg.t - self._pending[0][1].t < self.takeover_s:
            return []
        self.reason = (f"the simulator restarted (run {self.run or '-'} -> {run or '-'}) after "
                       f"t={self.last_t:.2f} s" if run is not None else
                       f"sim time went back from {self.last_t:.2f} s to "
                       f"{self._pending[0][1].t:.2f} s and went on from there")
        self.run, self.last_t, self._leap = self._pending_run, msg.t, None
        self.restarted = True
        pending, self._pending = self._pending, []
        self._seqs, self.doubled_reason = {}, None  # a new run: its own sequences
        for held_topic, held in pending:
            self._seqs[held_topic.leaf] = max(held.seq, self._seqs.get(held_topic.leaf, -1))
        return pending

    def _check_sequence(self, topic: Topic, msg: Message) -> None:
        """Count ``msg`` of the followed run if it repeats or goes back in its key's sequence."""
        newest = self._seqs.get(topic.leaf)
        if newest is None or msg.seq > newest:
            self._seqs[topic.leaf] = msg.seq
            return
        self.doubled += 1
        if self.doubled_reason is None:
            run = shown(self.run or "-")
            self.doubled_reason = (f"two publishers of {topic.leaf} in run {run} (seq "
                                   f"{msg.seq} after {newest}): another client speaks as the "
                                   "simulator")
        if self._log.ready():
            log.warning("%s (%d such messages so far)", self.doubled_reason, self.doubled)

    def _ours(self, run: str | None, t: float) -> bool:
        if run is not None and self.run is not None:
            return run == self.run
        return t >= self.last_t - TIME_SLACK_S  # no identity: judged by time alone

    def _clash(self) -> None:
        self.clashes += 1
        self.foreign += len(self._pending)
        self._pending = []
        if self._log.ready():
            log.warning("two simulator runs publish at once: following run %s and setting the "
                        "other aside (%d foreign messages, %d clashes so far)",
                        shown(self.run or "-"), self.foreign, self.clashes)
