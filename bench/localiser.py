"""Corner-localiser cost per scan on one core (ms), per world and preset.

Each sample: a random pose, its LiDAR scan (not timed), and the localiser stepping
from an estimate 0.1 m and 3 degrees off (as while tracking); the whole step is
timed: filters, lines, corners, matching, consensus and solve.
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
from shared.geometry import Pose2D  # noqa: E402
from shared.seeding import stream  # noqa: E402
from shared.world_loader import load_world  # noqa: E402


def measure(world_name: str, preset: str, scans: int) -> dict:
    world = load_world(world_name)
    rng = stream(0, "bench")
    poses = [world.sample_start(rng) for _ in range(scans)]
    took, errors = [], []
    with LidarModel(world, seed=1) as lidar:
        for k, truth in enumerate(poses):
            points = lidar.scan(truth)
            guess = Pose2D(truth.x + 0.1, truth.y - 0.05, truth.yaw + math.radians(3))
            loc = Localiser(world.rooms, PRESETS[preset], stream(k, "localiser"), guess)
            t0 = time.perf_counter()
            est = loc.step(points)
            took.append((time.perf_counter() - t0) * 1e3)
            errors.append(est.pose.distance_to(truth))
    return {"world": world_name, "preset": preset, "scans": scans,
            "step_ms_mean": round(statistics.fmean(took), 3),
            "step_ms_p50": round(percentile(took, 50), 3),
            "step_ms_p99": round(percentile(took, 99), 3),
            "error_after_one_step_m_median": round(statistics.median(errors), 4)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scans", type=int, default=200)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = [measure(w, p, args.scans) for w in ("simple", "box1", "box2")
            for p in ("seed", "robust")]
    emit("localiser_step", {"rows": rows}, args.out)


if __name__ == "__main__":
    main()
