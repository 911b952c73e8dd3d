"""The evaluator role: scores a trial from the messages it is fed, and knows when it ends.

An evaluator receives every message of its inputs in order (ground truth, contacts,
the localiser's estimate, ...), may publish progress messages, and at the end gives
a JSON-ready result and artefacts (file-name suffix -> bytes, e.g. ``".png"`` for
its map).
"""

from __future__ import annotations

from typing import Protocol

from shared import messages as m
from shared.keys import Topic
from shared.roles.node import Output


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


class EvaluatorNode:
    """Drives an :class:`Evaluator`: every message, in order, until it is done."""

    latest_only = False

    def __init__(self, evaluator: Evaluator, name: str) -> None:
        self.evaluator = evaluator
        self.name = name
        self.inputs = evaluator.inputs
        self.first_pose: m.Pose | None = None  # where the robot was when evaluation began

    @property
    def done(self) -> bool:
        return self.evaluator.done

    def receive(self, topic: Topic, msg: m.Message) -> list[Output]:
        if self.first_pose is None and isinstance(msg, m.Pose):
            self.first_pose = msg
        return self.evaluator.feed(topic, msg)

    def close(self) -> None:
        """Nothing to release: results are written by whoever runs the evaluator."""
