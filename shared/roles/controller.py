"""The controller role: decides a velocity command from the latest messages, once per period.

A controller declares the topics it reads; the first one paces it (a new message
there runs ``step``, at most once per period), the others are handed over as their
latest values. It returns a velocity command, which goes to ``cmd/auto`` stamped
with the pacing message's time, and optional state messages.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from shared import keys
from shared import messages as m
from shared.config import ConfigError
from shared.keys import Topic
from shared.robot import Twist
from shared.roles.node import FollowsRun, Output, RunWatch
from shared.schedule import PeriodSchedule
from shared.world import World


@dataclass(frozen=True)
class Decision:
    """One period's output: the command and any messages that explain it."""

    command: Twist
    messages: tuple[Output, ...] = ()


class Controller(Protocol):
    """An autonomous controller."""

    inputs: tuple[Topic, ...]  # inputs[0] paces the controller
    period_s: float

    def step(self, t: float, latest: Mapping[Topic, m.Message]) -> Decision:
        """Decide at sim time ``t`` from the latest message of each input seen so far."""
        ...


@dataclass(frozen=True)
class ControllerKind:
    """A registered controller: its parameter presets and how to build it."""

    name: str
    presets: Mapping[str, Any]
    build: Callable[[Any, np.random.Generator, World], Controller]  # (params, rng, world)
    default_preset: str
    summary: str = ""

    def make(self, preset: str, rng: np.random.Generator, world: World) -> Controller:
        """The controller with the named preset's parameters and its own random stream."""
        return self.build(self.preset(preset), rng, world)

    def preset(self, name: str) -> Any:
        if name not in self.presets:
            raise ConfigError(f"controller {self.name!r} has no preset {name!r}; "
                              f"use one of {', '.join(self.presets)}")
        return self.presets[name]


class ControllerNode(FollowsRun):
    """Drives a :class:`Controller`: keeps the latest inputs, steps when paced."""

    latest_only = True
    done = False

    def __init__(self, controller: Controller, name: str = "controller",
                 restart: Callable[[], Controller] | None = None) -> None:
        """``restart`` (live) builds a fresh controller when the simulator restarts."""
        if not controller.inputs:
            raise ConfigError(f"{type(controller).__name__}.inputs is empty; "
                              "name at least the topic that paces it")
        self.controller, self.name = controller, name
        self.schedule = PeriodSchedule(controller.period_s)
        self.latest: dict[Topic, m.Message] = {}
        self.restart, self.watch = restart, RunWatch()
        pacing, *others = controller.inputs
        self.inputs = (*others, pacing)  # at equal times the other inputs arrive first

    def receive(self, topic: Topic, msg: m.Message) -> list[Output]:
        if topic == self.controller.inputs[0] and self.restart is not None:  # live
            admitted = self.watch.follow(topic, msg, self._start_afresh)
            if not admitted:
                return []
            topic, msg = admitted[-1]  # the newest is what counts
        self.latest[topic] = msg
        if topic != self.controller.inputs[0] or not self.schedule.due(msg.t):
            return []
        decision = self.controller.step(msg.t, self.latest)
        c = decision.command
        return [(keys.CMD_AUTO, m.VelocityCommand(t=msg.t, vx=c.vx, vy=c.vy, wz=c.wz)),
                *decision.messages]

    def _start_afresh(self) -> None:
        """A new sim run: a new controller, no inputs, a new schedule."""
        assert self.restart is not None
        self.close()
        self.controller, self.latest = self.restart(), {}
        self.schedule = PeriodSchedule(self.controller.period_s)

    def close(self) -> None:
        close = getattr(self.controller, "close", None)
        if close is not None:
            close()
