"""Localiser cost per scan on one core (ms), per world and preset.

Each sample: a random pose and its LiDAR scan (not timed). The localiser's first step
starts from an estimate 0.1 m and 3 degrees off (the corner pipeline: filters, lines,
corners, matching, consensus, solve); then the robot moves 5 cm and 2 degrees and the
next step, the tracking step, is timed on that pose's scan (for ``robust``: matching
to the known walls). Errors are against the true pose after each step.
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
from services.lidar.model import LidarModel  # noqa: E402
from services.localiser.localiser import PRESETS, Localiser  # noqa: E402
from services.perception.walls import map_edges  # noqa: E402
from shared.geometry import Pose2D  # noqa: E402
from shared.seeding import stream  # noqa: E402
from shared.world_loader import load_world  # noqa: E402


def measure(world_name: str, preset: str, scans: int) -> dict:
    world = load_world(world_name)
    rng = stream(0, "bench")
    poses = [world.sample_start(rng) for _ in range(scans)]
    first, took, errors = [], [], []
    with LidarModel(world, seed=1) as lidar:
        for k, truth in enumerate(poses):
            moved = truth.compose(Pose2D(0.05, 0.02, math.radians(2)))
            points, later = lidar.scan(truth), lidar.scan(moved)
            guess = Pose2D(truth.x + 0.1, truth.y - 0.05, truth.yaw + math.radians(3))
            loc = Localiser(world.rooms, PRESETS[preset], stream(k, "localiser"), guess,
                            map_edges(world))
            t0 = time.perf_counter()
            loc.step(points)
            first.append((time.perf_counter() - t0) * 1e3)
            t0 = time.perf_counter()
            est = loc.step(later)
            took.append((time.perf_counter() - t0) * 1e3)
            errors.append(est.pose.distance_to(moved))
    return {"world": world_name, "preset": preset, "scans": scans,
            "first_step_ms_p50": round(percentile(first, 50), 3),
            "step_ms_mean": round(statistics.fmean(took), 3),
            "step_ms_p50": round(percentile(took, 50), 3),
            "step_ms_p99": round(percentile(took, 99), 3),
            "error_m_median": round(statistics.median(errors), 5),
            "error_m_p99": round(percentile(errors, 99), 5)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scans", type=int, default=200)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    worlds = ("simple", "box1", "box2", "two_rooms", "two_rooms_b")
    rows = [measure(w, p, args.scans) for w in worlds
            for p in ("seed", "robust")]
    emit("localiser_step", {"rows": rows}, args.out)


if __name__ == "__main__":
    main()
