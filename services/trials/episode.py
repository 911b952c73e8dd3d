"""A lock-step trial driven from outside, one control period at a time.

The same world, start, simulator, sensors, estimators and evaluator as
:func:`~services.trials.lockstep.run_task`, and the same pacing: an observation is due
at the first pacing message (the scan) of each control period. Instead of a
controller, the caller reads the observation and answers with a command, which
reaches the simulator before its next tick, as a controller's does. A trial driven
by the same commands gives the same result, bit for bit.
"""

from __future__ import annotations

from collections.abc import Mapping
from contextlib import ExitStack

from services.core.registry import TASKS
from services.sim.wire import CommandIntake
from services.trials.engine import engine
from services.trials.lockstep import Dispatcher, _sensing_nodes, _ticks
from services.trials.spec import TrialSpec
from shared import keys
from shared import messages as m
from shared.keys import Topic
from shared.roles.evaluator import EvaluatorNode
from shared.roles.node import Output
from shared.schedule import CONTROL_PERIOD_S, PeriodSchedule
from shared.seeding import stream
from shared.world import World
from shared.world_loader import load_world


class Tap:
    """Keeps the latest message of each input and flags each due observation."""

    def __init__(self, needs: tuple[Topic, ...]) -> None:
        pacing, *others = needs
        self.pacing, self.inputs = pacing, (*others, pacing)
        self.name = "episode"
        self.latest: dict[Topic, m.Message] = {}
        self.schedule = PeriodSchedule(CONTROL_PERIOD_S)
        self.due_t: float | None = None

    def receive(self, topic: Topic, msg: m.Message) -> list[Output]:
        self.latest[topic] = msg
        if topic == self.pacing and self.schedule.due(msg.t):
            self.due_t = msg.t
        return []

    def close(self) -> None:
        pass


class Episode:
    """One trial of ``spec`` (its task, world, seed and length); use as a context manager."""

    def __init__(self, spec: TrialSpec, needs: tuple[Topic, ...],
                 world: World | None = None) -> None:
        self.spec, self.needs = spec, needs
        self.task = TASKS.get(spec.task)
        self.world = world or load_world(spec.world)
        self.start = self.world.sample_start(stream(spec.seed, "start"))
        self.evaluator = self.task.evaluator(self.world, spec.duration_s)
        self.tap = Tap(needs)
        self._stack = ExitStack()
        try:
            sim = self._stack.enter_context(engine(spec.engine).simulator(
                self.world, spec.seed, self.start))
            nodes = _sensing_nodes(self.task, spec, self.world, self.start, self.tap, False,
                                   self._stack)
            self.dispatcher = Dispatcher([*nodes, self.tap,
                                          EvaluatorNode(self.evaluator, self.task.service),
                                          CommandIntake(sim)])
            self._ticks = _ticks(sim, self.dispatcher, self.evaluator, spec.duration_s)
        except BaseException:
            self._stack.close()
            raise
        self.t = 0.0

    def __enter__(self) -> Episode:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def advance(self) -> bool:
        """Run until the next observation is due; False when the trial has ended."""
        for t in self._ticks:
            self.t = t
            if self.tap.due_t is not None:
                self.t, self.tap.due_t = self.tap.due_t, None
                return True
        return False

    @property
    def latest(self) -> Mapping[Topic, m.Message]:
        return self.tap.latest

    def command(self, vx: float, vy: float, wz: float) -> None:
        """The command for the current period (it acts from the next tick on)."""
        self.dispatcher.publish(keys.CMD_AUTO, m.VelocityCommand(t=self.t, vx=vx, vy=vy, wz=wz))

    def close(self) -> None:
        self._stack.close()
