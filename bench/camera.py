"""Camera cost per 360-degree panorama on one core (ms): rendering, and JPEG encoding."""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.report import emit, percentile  # noqa: E402
from services.camera.model import CameraConfig, CameraModel  # noqa: E402
from services.camera.sensor import encode_image  # noqa: E402
from shared.seeding import stream  # noqa: E402
from shared.world_loader import load_world  # noqa: E402


def measure(world_name: str, config: CameraConfig, frames: int) -> dict:
    world = load_world(world_name)
    rng = stream(0, "bench")
    poses = [world.sample_start(rng) for _ in range(frames)]
    render, encode = [], []
    with CameraModel(world, config) as cam:
        cam.render(poses[0])
        for pose in poses:
            t0 = time.perf_counter()
            img = cam.render(pose)
            t1 = time.perf_counter()
            encode_image(img, config, 0.0)
            encode.append((time.perf_counter() - t1) * 1e3)
            render.append((t1 - t0) * 1e3)
    return {"world": world_name, "size": [config.width_px, config.height_px],
            "render_ms_mean": round(statistics.fmean(render), 3),
            "render_ms_p99": round(percentile(render, 99), 3),
            "jpeg_ms_mean": round(statistics.fmean(encode), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=100)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rows = [measure(w, CameraConfig(), args.frames) for w in ("two_rooms", "box2")]
    rows.append(measure("two_rooms", CameraConfig(width_px=480, height_px=120), args.frames))
    emit("camera_panorama", {"rows": rows}, args.out)


if __name__ == "__main__":
    main()
