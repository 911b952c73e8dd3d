"""One trial in lock-step in one process, built from a task's registered parts.

The simulator ticks; each tick's messages are routed in-process to the nodes that
take them, as the bus would deliver them: sensors sense at their period, the
controller decides at its period and its command reaches the simulator before the
next tick, the evaluator follows the ground truth. Sinks (such as the Zenoh mirror)
see every message. Same spec, same result, bit for bit.
"""

from __future__ import annotations

import time
from collections import defaultdict, deque
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import asdict
from pathlib import Path

from services.registry import CONTROLLERS, ESTIMATORS, SENSORS, TASKS
from services.sim.simulator import SimConfig, Simulator
from services.sim.wire import CommandIntake, state_messages
from services.trials.spec import TrialSpec
from shared.keys import Topic
from shared.messages import Message
from shared.results import write_bytes_atomic
from shared.roles.controller import Controller, ControllerKind, ControllerNode
from shared.roles.evaluator import EvaluatorNode
from shared.roles.node import Node
from shared.roles.sensor import SensorNode
from shared.roles.task import Task
from shared.schedule import CONTROL_PERIOD_S
from shared.seeding import stream
from shared.world_loader import load_world

Sink = Callable[[Topic, Message], None]
WALL_CLOCK_FIELDS = ("wall_s", "real_time_factor", "cost_ms_per_tick", "timing")


class Router:
    """Delivers each message to every node that takes its topic, then their outputs in turn."""

    def __init__(self, nodes: Sequence[Node], sinks: Sequence[Sink] = ()) -> None:
        self.takers: dict[Topic, list[Node]] = defaultdict(list)
        for node in nodes:
            for topic in node.inputs:
                self.takers[topic].append(node)
        self.sinks = tuple(sinks)
        self.cost_s: dict[str, float] = defaultdict(float)

    def wanted(self, topic: Topic) -> bool:
        """Whether anyone would see a message on ``topic`` (else it need not be made)."""
        return bool(self.sinks) or topic in self.takers

    def publish(self, topic: Topic, msg: Message) -> None:
        """Deliver ``msg``, then what it caused, in order: every node sees a message
        before anything made in reply to it (as on the bus, where a reply comes later)."""
        queue = deque([(topic, msg)])
        while queue:
            topic, msg = queue.popleft()
            for sink in self.sinks:
                sink(topic, msg)
            for node in self.takers.get(topic, ()):
                t0 = time.perf_counter()
                queue.extend(node.receive(topic, msg))
                self.cost_s[node.name] += time.perf_counter() - t0


def trial_parts(spec: TrialSpec) -> tuple[Task, ControllerKind, str]:
    """The task, its controller and the controller's preset; checks the spec's preset.

    The spec's preset selects the controller's parameters, or those of the estimator the
    task names in ``preset_of`` (the localiser's); a :class:`ConfigError` if it has none.
    """
    task = TASKS.get(spec.task)
    kind = CONTROLLERS.get(task.controller)
    if task.preset_of == "controller":
        kind.preset(spec.preset)
        return task, kind, spec.preset
    ESTIMATORS.get(task.preset_of).preset(spec.preset)
    return task, kind, task.controller_preset or kind.default_preset


def run_trial(spec: TrialSpec, out_dir: Path | None = None, sinks: Sequence[Sink] = ()
              ) -> dict:
    """Run the trial with its task's default controller; the JSON-ready result."""
    return run_task(TASKS.get(spec.task), spec, out_dir, sinks)


def _demand(controller: Controller, topic: Topic, on: bool) -> Callable[[], bool] | None:
    """Whether the controller wants ``topic`` now, for controllers that say so."""
    wants = getattr(controller, "wants", None)
    if not on or wants is None or topic not in controller.inputs:
        return None
    return lambda: wants(topic)


def run_task(task: Task, spec: TrialSpec, out_dir: Path | None = None,
             sinks: Sequence[Sink] = (), controller: Controller | None = None,
             on_demand: bool = True) -> dict:
    """Run ``task`` (with its default controller unless one is given).

    With ``on_demand``, a sensor whose controller says it does not want its messages
    right now (``wants(topic)``) skips its work; controllers that say so must not
    depend on what they said they did not want. Writes artefacts to ``out_dir/maps``.
    """
    wall0 = time.perf_counter()
    world = load_world(spec.world)
    start = world.sample_start(stream(spec.seed, "start"))
    if controller is None:
        _, kind, preset = trial_parts(spec)
        controller = kind.make(preset, stream(spec.seed, "controller"), world)
    evaluator = task.evaluator(world, spec.duration_s)
    with ExitStack() as stack:
        sim = stack.enter_context(Simulator(world, SimConfig(), seed=spec.seed, start=start))
        nodes: list[Node] = []
        for name in task.sensors:
            sensor = SENSORS.get(name).make(world, spec.seed)
            nodes.append(SensorNode(sensor, _demand(controller, sensor.topic, on_demand)))
            stack.callback(nodes[-1].close)
        for name in task.estimators:
            kind = ESTIMATORS.get(name)
            preset = spec.preset if task.preset_of == name else kind.default_preset
            nodes.append(kind.make(world, preset, stream(spec.seed, name), start))
            stack.callback(nodes[-1].close)
        control = ControllerNode(controller)
        stack.callback(control.close)
        nodes += [control, EvaluatorNode(evaluator, task.service), CommandIntake(sim)]
        router = Router(nodes, sinks)
        state = sim.observe()
        last_t = spec.duration_s + CONTROL_PERIOD_S  # in case the evaluator never ends
        while True:
            t0 = time.perf_counter()
            messages = state_messages(state, 0.0, router.wanted)
            router.cost_s["sim"] += time.perf_counter() - t0
            for topic, msg in messages:
                router.publish(topic, msg)
            if evaluator.done or state.t >= last_t:
                break
            t0 = time.perf_counter()
            state = sim.tick()
            router.cost_s["sim"] += time.perf_counter() - t0
    wall_s = time.perf_counter() - wall0
    periods = max(1.0, round(state.t / CONTROL_PERIOD_S))
    result = {"trial_id": spec.trial_id, **asdict(spec),
              "start": [round(v, 6) for v in start.to_xyt()], **evaluator.result(),
              "wall_s": round(wall_s, 3), "real_time_factor": round(state.t / wall_s, 2),
              "cost_ms_per_tick": {k: round(v * 1e3 / periods, 4)
                                   for k, v in sorted(router.cost_s.items())}}
    if out_dir is not None:
        for suffix, data in evaluator.artefacts(spec.trial_id).items():
            write_bytes_atomic(out_dir / "maps" / f"{spec.trial_id}{suffix}", data)
    return result


def deterministic_part(result: dict) -> dict:
    """The result without wall-clock fields: equal for equal specs, bit for bit."""
    return {k: v for k, v in result.items() if k not in WALL_CLOCK_FIELDS}
