"""LiDAR ray-casting cost per world (ms per scan): PyBullet's ray test and the numpy caster."""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import emit, percentile  # noqa: E402
from services.lidar.model import LidarConfig, LidarModel  # noqa: E402
from shared.lidar_filters import preprocess  # noqa: E402
from shared.seeding import stream  # noqa: E402
from shared.world_loader import load_world  # noqa: E402


def measure(world_name: str, config: LidarConfig, scans: int) -> dict:
    world = load_world(world_name)
    rng = stream(0, "bench")
    poses = [world.sample_start(rng) for _ in range(scans)]
    cast, filt = [], []
    with LidarModel(world, config, seed=1) as lidar:
        lidar.scan(poses[0])
        for pose in poses:
            t0 = time.perf_counter()
            points = lidar.scan(pose)
            t1 = time.perf_counter()
            preprocess(points.astype(float))
            cast.append((t1 - t0) * 1e3)
            filt.append((time.perf_counter() - t1) * 1e3)
    return {"world": world_name, "caster": config.caster, "rays": config.rays,
            "threads": config.threads,
            "scan_ms_mean": round(statistics.fmean(cast), 3),
            "scan_ms_p99": round(percentile(cast, 99), 3),
            "filters_ms_mean": round(statistics.fmean(filt), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scans", type=int, default=300)
    parser.add_argument("--out", default=None, help="also write the JSON here")
    args = parser.parse_args()
    configs = [LidarConfig(caster="pybullet", threads=1), LidarConfig(caster="pybullet",
                                                                      threads=0), LidarConfig()]
    rows = [measure(w, c, args.scans) for c in configs
            for w in ("simple", "box1", "box2", "two_rooms")]
    emit("lidar_scan", {"default_model": LidarConfig().__dict__, "rows": rows}, args.out)


if __name__ == "__main__":
    main()
