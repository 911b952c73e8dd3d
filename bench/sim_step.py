"""Simulator cost per 0.1 s of sim time (6 ticks) while driving, at each engine's step.

Both physics rates run in the same invocation: 120 Hz (the fast engine, 2 steps a tick)
and 240 Hz (the reference engine, 4 steps a tick).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import emit, percentile  # noqa: E402
from services.sim.simulator import SimConfig, Simulator  # noqa: E402
from services.trials.engine import ENGINES  # noqa: E402
from shared.robot import Twist  # noqa: E402
from shared.world_loader import load_world  # noqa: E402


def measure(world_name: str, sim_seconds: float, engine: str) -> dict:
    config = SimConfig(physics_hz=ENGINES[engine].physics_hz)
    with Simulator(load_world(world_name), config, seed=1) as sim:
        per_block, ticks_per_block = [], sim.config.tick_hz // 10
        blocks = round(sim_seconds * 10)
        wall0 = time.perf_counter()
        for k in range(blocks):
            sim.command("auto", Twist(1.0, 0.2 * math.sin(k / 10), 1.5 * math.cos(k / 25)))
            t0 = time.perf_counter()
            for _ in range(ticks_per_block):
                sim.tick()
            per_block.append((time.perf_counter() - t0) * 1e3)
        wall = time.perf_counter() - wall0
        contacts = sim.contacts
    return {"world": world_name, "engine": engine, "physics_hz": config.physics_hz,
            "sim_s": sim_seconds,
            "ms_per_0.1s_mean": round(statistics.fmean(per_block), 3),
            "ms_per_0.1s_p99": round(percentile(per_block, 99), 3),
            "real_time_factor": round(sim_seconds / wall, 1), "contacts": contacts}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sim-seconds", type=float, default=60.0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = [measure(w, args.sim_seconds, e) for w in ("simple", "box2", "two_rooms")
            for e in ("reference", "fast")]
    emit("sim_step", {"tick_hz": 60, "rows": rows}, args.out)


if __name__ == "__main__":
    main()
