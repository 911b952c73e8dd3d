"""The harness runs any task: a toy task defined only here, in lock-step and live.

The toy sensor measures the free distance ahead of the robot, the toy controller
drives forward until that distance drops under a metre, and the toy evaluator
records the robot's last pose. Nothing in the harness knows about them.
"""

from __future__ import annotations

import argparse
import math
import threading
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np
import pytest

from services.core.registry import CONTROLLERS, SENSORS, TASKS
from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import TrialSpec
from shared import keys
from shared import messages as m
from shared.bus import StopFlag
from shared.config import ConfigError
from shared.geometry import Pose2D
from shared.keys import Topic
from shared.robot import Twist
from shared.roles.controller import ControllerKind, ControllerNode, Decision
from shared.roles.evaluator import EvaluatorNode
from shared.roles.sensor import SensorKind, SensorNode
from shared.roles.task import Task
from shared.world import World
from shared.world_loader import load_world
from tests.conftest import free_port

STOP_GAP_M = 1.0
SPEED_MPS = 1.0


@dataclass(frozen=True, kw_only=True)
class Gap(m.Message):
    """Free distance straight ahead of the robot centre."""

    ahead_m: float  # m, to the first wall or box ahead


GAP = Topic("toy/gap", Gap, "toy sensor", "free distance ahead")


def gap_ahead(world: World, pose: Pose2D, step_m: float = 0.005) -> float:
    """March along the heading until a point lies inside a wall or box."""
    s = np.arange(0.0, 15.0, step_m)
    pts = np.column_stack([pose.x + s * math.cos(pose.yaw), pose.y + s * math.sin(pose.yaw)])
    inside = np.flatnonzero(world.clearance(pts) == 0.0)
    return float(s[inside[0]]) if len(inside) else math.inf


@dataclass(frozen=True)
class GapConfig:
    period_s: float = 0.1


class GapSensor:
    name = "toygap"
    topic = GAP

    def __init__(self, world: World, config: GapConfig, seed: int) -> None:
        self.world, self.period_s = world, config.period_s

    def sense(self, pose: m.Pose) -> Gap:
        return Gap(t=pose.t, ahead_m=gap_ahead(self.world, Pose2D(pose.x, pose.y, pose.yaw)))

    def close(self) -> None:
        pass


class StopBeforeWall:
    inputs = (GAP,)
    period_s = 0.1

    def __init__(self, params: float, rng: np.random.Generator, world: World) -> None:
        self.stop_gap_m = params

    def step(self, t: float, latest: Mapping[Topic, m.Message]) -> Decision:
        far = latest[GAP].ahead_m > self.stop_gap_m
        return Decision(Twist(SPEED_MPS if far else 0.0, 0.0, 0.0))


class LastPose:
    inputs = (keys.POSE,)

    def __init__(self, world: World, duration_s: float) -> None:
        self.duration_s, self.t0, self.last = duration_s, None, None

    @property
    def done(self) -> bool:
        return self.last is not None and self.last.t - self.t0 >= self.duration_s - 1e-9

    def feed(self, topic: Topic, msg: m.Message) -> list:
        if not self.done:
            self.t0 = msg.t if self.t0 is None else self.t0
            self.last = msg
        return []

    def result(self) -> dict:
        p = self.last
        return {"x": p.x, "y": p.y, "yaw": p.yaw, "vx": p.vx, "sim_duration_s": p.t - self.t0}

    def artefacts(self, title: str) -> dict[str, bytes]:
        return {}


TOY = Task(name="toy", sensors=("toygap",), controller="toy", evaluator=LastPose,
           service="toyeval", duration_s=15.0)


@pytest.fixture
def toy_registered() -> Iterator[None]:
    SENSORS.add("toygap", SensorKind("toygap", GapConfig, GapSensor))
    CONTROLLERS.add("toy", ControllerKind("toy", {"one-metre": STOP_GAP_M}, StopBeforeWall,
                                          default_preset="one-metre"))
    TASKS.add("toy", TOY)
    yield
    TASKS.remove("toy")
    CONTROLLERS.remove("toy")
    SENSORS.remove("toygap")


def final_gap(result: dict) -> float:
    return gap_ahead(load_world("simple"), Pose2D(result["x"], result["y"], result["yaw"]))


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_toy_task_runs_in_lock_step(toy_registered, seed: int) -> None:
    spec = TrialSpec(world="simple", seed=seed, preset="one-metre", duration_s=15.0,
                     task="toy")
    result = run_trial(spec)
    gap = final_gap(result)
    # commands every 0.1 s at 1 m/s, then 0.25 m to stop at 2 m/s^2
    assert STOP_GAP_M - 0.40 < gap <= STOP_GAP_M, result
    assert abs(result["vx"]) < 1e-6
    assert result["sim_duration_s"] == pytest.approx(15.0)
    assert {"sim", "toygap", "controller", "toyeval"} == set(result["cost_ms_per_tick"])
    assert deterministic_part(run_trial(spec)) == deterministic_part(result)


def test_registry_refuses_duplicates_and_names_the_known(toy_registered) -> None:
    with pytest.raises(ConfigError, match="already registered"):
        TASKS.add("toy", TOY)
    with pytest.raises(ConfigError, match="did you mean 'toy'"):
        TASKS.check("tox")
    with pytest.raises(ConfigError, match="has no preset 'fast'"):
        run_trial(TrialSpec(world="simple", seed=1, preset="fast", task="toy"))


def bus_args(endpoint: str) -> argparse.Namespace:
    return argparse.Namespace(robot="r0", mode="client", connect=[endpoint], listen=None,
                              zenoh_config=None)


@pytest.mark.integration
def test_toy_task_runs_live_through_serve(toy_registered, services) -> None:
    from shared.bus.service import serve

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    services("router", "--listen", endpoint)
    world = load_world("simple")
    evaluator = LastPose(world, 6.0)
    nodes = [SensorNode(SENSORS.get("toygap").make(world, 0)),
             ControllerNode(CONTROLLERS.get("toy").make("one-metre", np.random.default_rng(0),
                                                       world))]
    stop = StopFlag()
    threads = [threading.Thread(target=serve, args=(node, bus_args(endpoint), stop))
               for node in nodes]
    for thread in threads:
        thread.start()
    time.sleep(1.0)  # the controller is on the bus before the robot starts
    sim = services("sim", "--connect", endpoint, "--world", "simple", "--start", "1.5,0,0",
                   "--speed", "2")
    try:
        report = serve(EvaluatorNode(evaluator, "toyeval"), bus_args(endpoint), StopFlag())
    finally:
        stop.set()
        for thread in threads:
            thread.join(timeout=10)
    assert evaluator.done and report.received > 300 and report.dropped == 0
    result = evaluator.result()
    assert result["x"] > 1.5 + 2.0, sim.output()  # it drove toward the east wall ...
    assert STOP_GAP_M - 0.45 < final_gap(result) <= STOP_GAP_M  # ... and stopped before it
    assert abs(result["vx"]) < 1e-3
    assert not any(thread.is_alive() for thread in threads)
