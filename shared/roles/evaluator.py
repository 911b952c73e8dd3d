"""The evaluator role: scores a trial from the messages it is fed, and knows when it ends.

An evaluator receives every message of its inputs in order (ground truth, contacts,
the localiser's estimate, ...), may publish progress messages, and at the end gives
a JSON-ready result and artefacts (file-name suffix -> bytes, e.g. ``".png"`` for
its map).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from shared import messages as m
from shared.keys import Topic
from shared.roles.gaps import DriveWatch, GapWatch
from shared.roles.node import FollowsRun, Output, RunWatch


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


ClosedTrial = Callable[["EvaluatorNode", str], None]  # a trial cut short, and why
Fed = Callable[[Topic, m.Message], None]
Decided = Callable[["Checkpoint | None"], None]  # the checkpoint resumed, or None


@dataclass
class Checkpoint:
    """What a live evaluator that stopped had been fed of its trial (oldest first)."""

    fed: list[tuple[Topic, m.Message]]
    written: bool = False  # whether it wrote the trial's partial result when it stopped

    @property
    def run(self) -> str | None:
        return next((msg.run for _, msg in self.fed if isinstance(msg, m.Pose)), None)

    @property
    def last_t(self) -> float:
        return max((msg.t for _, msg in self.fed if isinstance(msg, m.Pose)), default=0.0)


class EvaluatorNode(FollowsRun):
    """Drives an :class:`Evaluator`: every message, in order, until it is done.

    Live, give it ``restart`` (a new evaluator) and ``on_closed``: poses are then sorted by
    simulator run (:class:`~shared.roles.node.RunWatch`); when the simulator restarts
    mid-trial, the trial so far is handed to ``on_closed`` with the reason (to be
    written as invalid) and a new trial begins with the new run. ``on_fed`` sees every
    message the evaluator takes (for a checkpoint), and :meth:`take_up` a checkpoint
    that the first pose then resumes, or closes if its run is gone (``on_decided`` is
    told which).

    The node watches the sim's poses for holes (:class:`~shared.roles.gaps.GapWatch`) and
    for an autonomous base left without commands (:class:`~shared.roles.gaps.DriveWatch`);
    :meth:`result` adds both to the evaluator's, and too much of either makes the trial
    invalid.
    """

    latest_only = False

    def __init__(self, evaluator: Evaluator, name: str,
                 restart: Callable[[], Evaluator] | None = None,
                 on_closed: ClosedTrial | None = None, on_fed: Fed | None = None,
                 on_decided: Decided | None = None) -> None:
        self.evaluator = evaluator
        self.name = name
        self.inputs = evaluator.inputs
        self.first_pose: m.Pose | None = None  # where the robot was when evaluation began
        self.restart, self.on_closed, self.on_fed = restart, on_closed, on_fed
        self.on_decided = on_decided
        self.watch = RunWatch()
        self.gaps, self.drive = GapWatch(), DriveWatch()
        self.resumed: dict | None = None
        self._checkpoint: Checkpoint | None = None
        self._held: list[tuple[Topic, m.Message]] = []  # until the first pose decides
        self._replaying = False

    @property
    def done(self) -> bool:
        return self.evaluator.done

    def wants_at(self, topic: Topic, t: float) -> bool:
        """Whether the evaluator would act on ``topic`` at ``t`` (always, unless it says)."""
        wants = getattr(self.evaluator, "wants_at", None)
        return True if wants is None else wants(topic, t)

    def take_up(self, checkpoint: Checkpoint) -> None:
        """Resume ``checkpoint`` if the first pose is of its run and not older than it."""
        if checkpoint.fed:
            self._checkpoint = checkpoint

    def receive(self, topic: Topic, msg: m.Message) -> list[Output]:
        if self._checkpoint is not None:
            if not isinstance(msg, m.Pose):
                self._held.append((topic, msg))
                return []
            self._decide(msg)
            held, self._held = self._held, []
            for t_, msg_ in held:
                self.receive(t_, msg_)
        if self.restart is None:  # lock-step: one run only
            return self._feed(topic, msg)
        if isinstance(msg, m.Contact):  # an event of the followed run only
            return self._feed(topic, msg) if self.watch.admits_event(msg) else []
        if not isinstance(msg, m.Pose):
            return self._feed(topic, msg)
        admitted = self.watch.follow(topic, msg, self._start_afresh)
        return [out for topic, msg in admitted for out in self._feed(topic, msg)]

    def _start_afresh(self) -> None:
        """A new sim run: the old trial is closed (and written), a new one begins."""
        assert self.restart is not None
        if self.on_closed is not None:
            self.on_closed(self, self.watch.reason)
        self.evaluator, self.first_pose = self.restart(), None
        autonomous = self.drive.auto  # its controller must take up the new run, too
        self.gaps, self.drive = GapWatch(), DriveWatch()
        self.drive.auto = autonomous
        self.resumed = None

    def _decide(self, pose: m.Pose) -> None:
        """The first live pose after :meth:`take_up`: resume, or close the checkpoint."""
        checkpoint, self._checkpoint = self._checkpoint, None
        if checkpoint.run == pose.run and pose.t >= checkpoint.last_t:
            self._replaying = True
            try:
                for topic, msg in checkpoint.fed:
                    self.receive(topic, msg)
            finally:
                self._replaying = False
            self.resumed = {"count": 1, "at_s": round(checkpoint.last_t, 6),
                            "unevaluated_s": round(pose.t - checkpoint.last_t, 6)}
            if self.on_decided is not None:
                self.on_decided(checkpoint)
            return
        if self.on_decided is not None:
            self.on_decided(None)
        if not checkpoint.written and self.on_closed is not None and self.restart:
            earlier = EvaluatorNode(self.restart(), self.name)
            for topic, msg in checkpoint.fed:
                earlier.receive(topic, msg)
            self.on_closed(earlier, f"the evaluator stopped at t={checkpoint.last_t:.2f} s and its "
                           f"sim run {checkpoint.run} was gone when it came back")

    def _feed(self, topic: Topic, msg: m.Message) -> list[Output]:
        if self.on_fed is not None and not self._replaying:
            self.on_fed(topic, msg)
        out = self.evaluator.feed(topic, msg)
        if self.first_pose is None and isinstance(msg, m.Pose) and \
                getattr(self.evaluator, "started", True):  # the pose that began the trial
            self.first_pose = msg
        if self.first_pose is not None and isinstance(msg, m.Pose):
            self.gaps.see(msg.t, msg.seq if self.restart is not None else None)
            self.drive.see(msg.t, msg.driven_by)
        return out

    def result(self) -> dict:
        """The evaluator's result, with the holes in its poses and any resumption."""
        result = {**self.evaluator.result(), "gaps": self.gaps.result(),
                  "undriven": self.drive.result()}
        if self.resumed is not None:
            result["resumed"] = self.resumed
        doubled = self.watch.doubled_reason
        if doubled is not None:
            result["second_stream"] = self.watch.doubled
        reason = doubled or self.gaps.reason or self.drive.reason
        if reason is not None and result.get("valid", True):
            result |= {"valid": False, "invalid_reason": reason}
        return result

    def close(self) -> None:
        """Nothing to release: results are written by whoever runs the evaluator."""
