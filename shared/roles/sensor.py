"""The sensor role: senses the simulated world from the true pose, once per period.

A sensor is handed the ground-truth ``sim/pose`` message and returns one message
(a LiDAR scan, a camera image), stamped with the pose's time. :class:`SensorNode`
runs it at the first pose of each period, in a lock-step trial and live alike.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from shared import keys
from shared import messages as m
from shared.keys import Topic
from shared.roles.node import FollowsRun, Output, RunWatch
from shared.schedule import PeriodSchedule
from shared.world import World


class Sensor(Protocol):
    """A sensor model: ``sense`` one message from the robot's true pose."""

    name: str         # its service name, e.g. "lidar"
    topic: Topic      # the topic its messages go to
    period_s: float   # sim seconds between two messages

    def sense(self, pose: m.Pose) -> m.Message:
        """The message the sensor produces with the robot at ``pose`` (stamped ``pose.t``)."""
        ...

    def close(self) -> None: ...


@dataclass(frozen=True)
class SensorKind:
    """A registered sensor: its typed config (its service's flags) and how to build it."""

    name: str
    config: type
    build: Callable[[World, Any, int], Sensor]  # (world, config, seed) -> sensor

    def make(self, world: World, seed: int, config: Any = None) -> Sensor:
        """The sensor in ``world`` with its noise seeded; ``config`` defaults to the config's."""
        return self.build(world, config if config is not None else self.config(), seed)


class SensorNode(FollowsRun):
    """Drives a :class:`Sensor` from ``sim/pose`` messages."""

    inputs = (keys.POSE,)
    latest_only = True
    done = False

    def __init__(self, sensor: Sensor, wanted: Callable[[], bool] | None = None,
                 live: bool = False) -> None:
        """``live``: poses come from a bus, so they are sorted by simulator run (a
        foreign pose is never sensed from) and a new run starts the schedule afresh."""
        self.sensor = sensor
        self.name = sensor.name
        self.schedule = PeriodSchedule(sensor.period_s)
        self.wanted = wanted  # in one process: skip the work when no one would look
        self.watch = RunWatch() if live else None

    def wants_at(self, topic: Topic, t: float) -> bool:
        """Whether a pose at sim time ``t`` would be sensed from (its period's first)."""
        return self.schedule.would_be_due(t)

    def receive(self, topic: Topic, msg: m.Message) -> list[Output]:
        if self.watch is not None and isinstance(msg, m.Pose):
            admitted = self.watch.follow(topic, msg, self._start_afresh)
            if not admitted:
                return []
            msg = admitted[-1][1]  # the newest pose is the one to sense from
        if not isinstance(msg, m.Pose) or not self.schedule.due(msg.t):
            return []
        if self.wanted is not None and not self.wanted():
            return []
        return [(self.sensor.topic, self.sensor.sense(msg))]

    def _start_afresh(self) -> None:
        self.schedule = PeriodSchedule(self.sensor.period_s)

    def close(self) -> None:
        self.sensor.close()
