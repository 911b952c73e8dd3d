"""One trial in lock-step in one process, built from a task's registered parts.

The simulator ticks; each tick's messages are routed in-process to the nodes that
take them, as the bus would deliver them: sensors sense at their period, the
controller decides at its period and its command reaches the simulator before the
next tick, the evaluator follows the ground truth. Sinks (such as the Zenoh mirror)
see every message. Same spec, same result, bit for bit.
"""

from __future__ import annotations

import logging
import time
from collections import defaultdict, deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack
from pathlib import Path

from services.core.registry import CONTROLLERS, ESTIMATORS, SENSORS, TASKS
from services.sim.drive import DrivenRobot
from services.sim.wire import STATE_TOPICS, CommandIntake, state_messages
from services.trials.engine import engine
from services.trials.spec import TrialSpec, spec_fields
from shared import keys
from shared.keys import Topic
from shared.messages import Message
from shared.provenance import made_with
from shared.results import write_bytes_atomic
from shared.robot import RobotState
from shared.roles.controller import Controller, ControllerKind, ControllerNode
from shared.roles.evaluator import EvaluatorNode
from shared.roles.node import Node
from shared.roles.plugin import SOURCE_OF, ControllerError, PluginController
from shared.roles.sensor import SensorNode
from shared.roles.task import Task
from shared.schedule import CONTROL_PERIOD_S
from shared.seeding import stream
from shared.world import World
from shared.world_loader import load_world

log = logging.getLogger("zencomp.trial")
Sink = Callable[[Topic, Message], None]
WALL_CLOCK_FIELDS = ("wall_s", "real_time_factor", "cost_ms_per_tick", "timing",
                     "controller_timing", "sync", "made_with")


class Dispatcher:
    """Delivers each message to every node that takes its topic, then their outputs in turn."""

    def __init__(self, nodes: Sequence[Node], sinks: Sequence[Sink] = ()) -> None:
        self.takers: dict[Topic, list[Node]] = defaultdict(list)
        for node in nodes:
            for topic in node.inputs:
                self.takers[topic].append(node)
        self.sinks = tuple(sinks)
        self.cost_s: dict[str, float] = defaultdict(float)
        # per topic with takers: their wants_at gates, or None if one of them takes all
        self._gates: dict[Topic, tuple[Callable[[Topic, float], bool], ...] | None] = {}
        for topic, takers in self.takers.items():
            gates = tuple(getattr(n, "wants_at", None) for n in takers)
            self._gates[topic] = None if self.sinks or None in gates else gates

    def wants(self, topic: Topic, t: float) -> bool:
        """Whether anyone would act on a message of ``topic`` at sim time ``t`` (else it
        need not be made): a topic with no taker, or whose every taker says it would ignore
        it then (``wants_at(topic, t)``), is not wanted. Sinks see everything, so with a
        sink every message is made."""
        if topic not in self._gates:
            return bool(self.sinks)
        takers = self._gates[topic]
        return takers is None or any(w(topic, t) for w in takers)

    def wanted_at(self, t: float) -> Callable[[Topic], bool]:
        """:meth:`wants` at sim time ``t``, as a predicate on topics."""
        return lambda topic: self.wants(topic, t)

    def takes(self, topic: Topic) -> bool:
        """Whether any node or sink ever takes ``topic``."""
        return bool(self.sinks) or topic in self._gates

    def state_wanted_at(self, t: float) -> bool:
        """Whether a sim state at ``t`` would make a message anyone acts on (a contact
        event aside, which the simulator reports however quietly it ticks)."""
        return any(self.wants(topic, t) for topic in STATE_TOPICS)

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


def run_trial(spec: TrialSpec, out_dir: Path | None = None, sinks: Sequence[Sink] = (),
              artefacts: dict[str, bytes] | None = None) -> dict:
    """Run the trial with its task's default controller; the JSON-ready result."""
    return run_task(TASKS.get(spec.task), spec, out_dir, sinks, artefacts=artefacts)


def _demand(controller: Controller, topic: Topic, on: bool) -> Callable[[], bool] | None:
    """Whether the controller wants ``topic`` now, for controllers that say so."""
    wants = getattr(controller, "wants", None)
    if not on or wants is None or topic not in controller.inputs:
        return None
    return lambda: wants(topic)


def build_controller(spec: TrialSpec, world: World) -> Controller:
    """The spec's controller (a built-in or a plug-in file), or else the task's own."""
    rng = stream(spec.seed, "controller")
    if spec.controller:
        from services.core.plugins import make_controller, parse_ref
        return make_controller(parse_ref(spec.controller), spec.controller_config, rng, world)
    _, kind, preset = trial_parts(spec)
    return kind.make(preset, rng, world)


def run_task(task: Task, spec: TrialSpec, out_dir: Path | None = None,
             sinks: Sequence[Sink] = (), controller: Controller | None = None,
             on_demand: bool = True, artefacts: dict[str, bytes] | None = None) -> dict:
    """Run ``task`` (with the spec's controller, or the task's own, unless one is given).

    With ``on_demand``, a sensor whose controller says it does not want its messages
    right now (``wants(topic)``) skips its work; controllers that say so must not
    depend on what they said they did not want. Writes artefacts to ``out_dir/maps``,
    or puts them in ``artefacts`` (by name, ``maps/ID.png``) for the caller to write.
    A controller that raises or commands nonsense ends the trial as failed: the
    result says so, with the message and the traceback, instead of raising.
    """
    wall0 = time.perf_counter()
    world = load_world(spec.world)
    start = world.sample_start(stream(spec.seed, "start"))
    head = {"trial_id": spec.trial_id, **spec_fields(spec),
            "start": [round(v, 6) for v in start.to_xyt()]}
    evaluator = task.evaluator(world, spec.duration_s)
    t = 0.0
    with ExitStack() as stack:
        try:
            controller = controller or build_controller(spec, world)
            control = ControllerNode(controller)
            stack.callback(control.close)
            sim = stack.enter_context(engine(spec.engine).simulator(world, spec.seed, start))
            nodes = _sensing_nodes(task, spec, world, start, controller, on_demand, stack)
            judge = EvaluatorNode(evaluator, task.service)
            dispatcher = Dispatcher([*nodes, control, judge, CommandIntake(sim)], sinks)
            for tick_t in _ticks(sim, dispatcher, evaluator, spec.duration_s):
                t = tick_t  # kept for a failure's report
        except ControllerError as exc:
            log.warning("trial %s failed: %s", spec.trial_id, exc)
            return {**head, "made_with": made_with(), "failed": True, "error": str(exc),
                    "traceback": exc.details,
                    "failed_at_s": round(t, 6), "wall_s": round(time.perf_counter() - wall0, 3)}
    wall_s = time.perf_counter() - wall0
    periods = max(1.0, round(t / CONTROL_PERIOD_S))
    result = {**head, **judge.result(), "made_with": made_with(),
              "wall_s": round(wall_s, 3), "real_time_factor": round(t / wall_s, 2),
              "cost_ms_per_tick": {k: round(v * 1e3 / periods, 4)
                                   for k, v in sorted(dispatcher.cost_s.items())}}
    if isinstance(controller, PluginController):
        states = {k: round(v, 6) for k, v in sorted(controller.state_s.items())}
        result["controller_states_s"], result["lost_s"] = states, states.get("LOST", 0.0)
        if "TRANSFER" in states:  # a controller that reports transfers (plan, crossing)
            result["transfer_pct"] = round(100.0 * states["TRANSFER"] / max(t, 1e-9), 3)
        result |= {k: v for k, v in controller.report().items() if k not in result}
        result["controller_timing"] = timing = controller.timing()
        if timing["slower_than_period"]:
            log.warning("%s takes %.1f ms per step, more than its %.0f ms period: live, it "
                        "would fall behind", controller.name, timing["ms_per_step_mean"],
                        controller.period_s * 1e3)
    if out_dir is not None or artefacts is not None:
        for suffix, data in evaluator.artefacts(spec.trial_id).items():
            name = f"maps/{spec.trial_id}{suffix}"
            if artefacts is not None:
                artefacts[name] = data
            else:
                write_bytes_atomic(out_dir / name, data)
    return result


def _sensing_nodes(task: Task, spec: TrialSpec, world: World, start, controller: Controller,
                   on_demand: bool, stack: ExitStack) -> list[Node]:
    """The task's sensors and estimators, closed with ``stack``."""
    nodes: list[Node] = []
    for name in task.sensors:
        sensor_kind = SENSORS.get(name)
        sensor = sensor_kind.make(world, spec.seed,
                                  engine(spec.engine).sensor_config(sensor_kind.config))
        nodes.append(SensorNode(sensor, _demand(controller, sensor.topic, on_demand)))
        stack.callback(nodes[-1].close)
    needed = [name for topic in controller.inputs
              if (name := SOURCE_OF.get(topic)) in ESTIMATORS.names()]
    for name in dict.fromkeys([*task.estimators, *needed]):  # the task's, then the controller's
        kind = ESTIMATORS.get(name)
        preset = spec.preset if task.preset_of == name else kind.default_preset
        nodes.append(kind.make(world, preset, stream(spec.seed, name), start))
        stack.callback(nodes[-1].close)
    return nodes


def _ticks(sim: DrivenRobot, dispatcher: Dispatcher, evaluator,
           duration_s: float) -> Iterator[float]:
    """Publish each tick's state and step the simulator; yields sim time until the end.

    A tick whose state no one would take is stepped quietly (no state built), and the
    odometry is not integrated when no one takes it: the same results, less work.
    """
    state: RobotState | None = sim.observe()
    sim.odometry_on = dispatcher.takes(keys.ODOM)
    last_t = duration_s + CONTROL_PERIOD_S  # in case the evaluator never ends
    while True:
        if state is not None:
            t0 = time.perf_counter()
            messages = state_messages(state, 0.0, dispatcher.wanted_at(state.t))
            dispatcher.cost_s["sim"] += time.perf_counter() - t0
            for topic, msg in messages:
                dispatcher.publish(topic, msg)
        t = sim.t
        yield t
        if evaluator.done or t >= last_t:
            return
        t0 = time.perf_counter()
        state = sim.tick(quiet=not dispatcher.state_wanted_at(sim.next_tick_t))
        dispatcher.cost_s["sim"] += time.perf_counter() - t0


def deterministic_part(result: dict) -> dict:
    """The result without wall-clock fields: equal for equal specs, bit for bit."""
    return {k: v for k, v in result.items() if k not in WALL_CLOCK_FIELDS}
