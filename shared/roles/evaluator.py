"""The evaluator role: scores a trial from the messages it is fed, and knows when it ends.

An evaluator receives every message of its inputs in order (ground truth, contacts,
the localiser's estimate, ...), may publish progress messages, and at the end gives
a JSON-ready result and artefacts (file-name suffix -> bytes, e.g. ``".png"`` for
its map).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from shared import messages as m
from shared.keys import Topic
from shared.roles.node import Output, RunWatch


class Evaluator(Protocol):
    """Scores one trial."""

    inputs: tuple[Topic, ...]  # every message of these, in time order

    def feed(self, topic: Topic, msg: m.Message) -> list[Output]:
        """Take one message; return progress messages to publish (often none)."""
        ...

    @property
    def done(self) -> bool:
        """True once the trial is over (its duration reached, or its goal)."""
        ...

    def result(self) -> dict:
        """The metrics so far, as plain JSON values."""
        ...

    def artefacts(self, title: str) -> dict[str, bytes]:
        """Files that show the trial, by file-name suffix (``".png"``: the map)."""
        ...


ClosedTrial = Callable[[Evaluator, "m.Pose | None", str], None]


class EvaluatorNode:
    """Drives an :class:`Evaluator`: every message, in order, until it is done.

    Live, give it ``restart`` (a new evaluator) and ``on_closed``: poses are then sorted by
    simulator run (:class:`~shared.roles.node.RunWatch`); when the simulator restarts
    mid-trial, the trial so far is handed to ``on_closed`` with the reason (to be
    written as invalid) and a new trial begins with the new run.
    """

    latest_only = False

    def __init__(self, evaluator: Evaluator, name: str,
                 restart: Callable[[], Evaluator] | None = None,
                 on_closed: ClosedTrial | None = None) -> None:
        self.evaluator = evaluator
        self.name = name
        self.inputs = evaluator.inputs
        self.first_pose: m.Pose | None = None  # where the robot was when evaluation began
        self.restart, self.on_closed = restart, on_closed
        self.watch = RunWatch()
        self.restarts = 0

    @property
    def done(self) -> bool:
        return self.evaluator.done

    def wants_at(self, topic: Topic, t: float) -> bool:
        """Whether the evaluator would act on ``topic`` at ``t`` (always, unless it says)."""
        wants = getattr(self.evaluator, "wants_at", None)
        return True if wants is None else wants(topic, t)

    @property
    def foreign(self) -> int:
        """Poses set aside (see :class:`~shared.roles.node.RunWatch`)."""
        return self.watch.set_aside

    def receive(self, topic: Topic, msg: m.Message) -> list[Output]:
        if self.restart is None:  # lock-step: one run only
            return self._feed(topic, msg)
        if isinstance(msg, m.Contact):  # an event of the followed run only
            if self.watch.run is not None and msg.run != self.watch.run:
                self.watch.foreign += 1
                return []
            return self._feed(topic, msg)
        if not isinstance(msg, m.Pose):
            return self._feed(topic, msg)
        admitted = self.watch.check(topic, msg)
        if self.watch.restarted:
            if self.on_closed is not None:
                self.on_closed(self.evaluator, self.first_pose, self.watch.reason)
            self.evaluator, self.first_pose = self.restart(), None
            self.restarts += 1
        return [out for topic, msg in admitted for out in self._feed(topic, msg)]

    def _feed(self, topic: Topic, msg: m.Message) -> list[Output]:
        out = self.evaluator.feed(topic, msg)
        if self.first_pose is None and isinstance(msg, m.Pose) and \
                getattr(self.evaluator, "started", True):  # the pose that began the trial
            self.first_pose = msg
        return out

    def close(self) -> None:
        """Nothing to release: results are written by whoever runs the evaluator."""
