"""One coverage trial in lock-step in one process, composed of the services' own cores.

Every 0.1 s of sim time: the LiDAR model casts a scan from the true pose, the
sweep controller decides, and the simulator runs 0.1 s with that command while the
evaluator follows the ground truth. Same spec, same result, bit for bit.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from services.controller.sweep import PRESETS, Decision, SweepController
from services.coverage.evaluator import CoverageConfig, CoverageEvaluator
from services.coverage.render import render_map, write_png_atomic
from services.lidar.model import LidarConfig, LidarModel
from services.sim.base import Twist
from services.sim.simulator import RobotState, SimConfig, Simulator
from shared.seeding import stream
from shared.world import load_world

CONTROL_PERIOD_S = 0.1
LIDAR = LidarConfig()  # the sensor every lock-step trial uses


@dataclass(frozen=True)
class TrialSpec:
    """Everything that determines a trial's outcome."""

    world: str
    seed: int
    preset: str = "paper"
    duration_s: float = 180.0
    task: str = "coverage"
    index: int | None = None  # position in a campaign, for a readable id

    def __post_init__(self) -> None:
        if self.task != "coverage":
            raise ValueError(f"unknown task {self.task!r}; available: coverage")
        if self.preset not in PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}; use one of {sorted(PRESETS)}")
        if self.duration_s <= 0 or self.seed < 0:
            raise ValueError("duration_s must be > 0 and seed >= 0")

    @property
    def trial_id(self) -> str:
        tail = f"{self.index:03d}" if self.index is not None else f"s{self.seed}"
        return f"{self.task}-{self.world}-{self.preset}-{tail}"


def trial_seed(campaign_seed: int, world: str, index: int) -> int:
    """The seed of trial ``index`` in ``world`` of a campaign (independent of workers)."""
    seq = np.random.SeedSequence(campaign_seed, spawn_key=(zlib.crc32(world.encode()), index))
    return int(seq.generate_state(1)[0])


Observer = Callable[[RobotState, np.ndarray | None, Decision | None, CoverageEvaluator], None]


def run_trial(spec: TrialSpec, out_dir: Path | None = None,
              observer: Observer | None = None) -> dict:
    """Run the trial; returns the JSON-ready result (and writes the PNG map if asked)."""
    wall0 = time.perf_counter()
    world = load_world(spec.world)
    start = world.sample_start(stream(spec.seed, "start"))
    sim_config = SimConfig()
    ticks_per_control = round(CONTROL_PERIOD_S * sim_config.tick_hz)
    controller = SweepController(PRESETS[spec.preset], stream(spec.seed, "controller"))
    evaluator = CoverageEvaluator(world, start, CoverageConfig(duration_s=spec.duration_s),
                                  sim_config.robot)
    timing = {"physics": 0.0, "raycast": 0.0, "controller": 0.0, "evaluator": 0.0}
    clock = time.perf_counter
    with Simulator(world, sim_config, seed=spec.seed, start=start) as sim, \
            LidarModel(world, LIDAR, seed=spec.seed) as lidar:
        state = sim.observe()
        evaluator.update(state.t, state.pose)
        while not evaluator.done:
            t0 = clock()
            points = lidar.scan(state.pose)
            t1 = clock()
            decision = controller.step(points)
            t2 = clock()
            sim.command("auto", Twist(decision.vx, decision.vy, decision.wz), state.t)
            if observer:
                observer(state, points, decision, evaluator)
            for _ in range(ticks_per_control):
                t3 = clock()
                state = sim.tick()
                t4 = clock()
                evaluator.update(state.t, state.pose)
                if state.contact_xy is not None and not evaluator.done:
                    evaluator.add_contacts(1)
                timing["physics"] += t4 - t3
                timing["evaluator"] += clock() - t4
                if observer:
                    observer(state, None, None, evaluator)
            timing["raycast"] += t1 - t0
            timing["controller"] += t2 - t1
    wall_s = time.perf_counter() - wall0
    result = {"trial_id": spec.trial_id, **asdict(spec),
              "start": [round(v, 6) for v in start.to_xyt()], **evaluator.result(),
              "wall_s": round(wall_s, 3),
              "real_time_factor": round(evaluator.elapsed_s / wall_s, 2),
              "cost_ms_per_tick": {k: round(v * 1e3 / max(1, evaluator.elapsed_s * 10), 4)
                                   for k, v in timing.items()}}
    if out_dir is not None:
        title = f"{spec.trial_id}  tiles {result['tiles_pct']:.1f}%  swept " \
                f"{result['swept_pct']:.1f}%"
        write_png_atomic(out_dir / "maps" / f"{spec.trial_id}.png", render_map(evaluator, title))
    return result


def deterministic_part(result: dict) -> dict:
    """The result without wall-clock fields: equal for equal specs, bit for bit."""
    return {k: v for k, v in result.items()
            if k not in ("wall_s", "real_time_factor", "cost_ms_per_tick")}
