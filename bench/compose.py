"""The Docker deployment: image size, compose up -> first scan on the host, controller kill
-> robot stopped, compose down, and the wall time of a campaign submitted from the host to
the ``cluster`` profile with 1 and 2 worker containers.

Needs a Docker engine; builds the image with .ci/base-image.sh (no registry needed).
"""

from __future__ import annotations

import argparse
import io
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import msgpack
import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import emit  # noqa: E402
from tests.conftest import client_config, free_port  # noqa: E402
from tests.dockerstack import Stack, build_image  # noqa: E402


def live_figures(tmp: Path) -> dict:
    port = free_port()
    stack = Stack(f"zcb{port}", port, tmp / "live", ZENCOMP_PRESET="final")
    poses: list[tuple[float, dict]] = []
    first_scan: list[float] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.monotonic()
        key = str(sample.key_expr)
        with lock:
            if key.endswith("lidar/scan") and not first_scan:
                first_scan.append(now)
            elif key.endswith("sim/pose"):
                poses.append((now, msgpack.unpackb(sample.payload.to_bytes())))

    t_up = time.monotonic()
    stack.run("up", "-d")
    try:
        with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as session:
            sub = session.declare_subscriber("robot/r0/**", on_sample)
            while not first_scan and time.monotonic() - t_up < 120:
                time.sleep(0.05)
            deadline = time.monotonic() + 30
            while time.monotonic() < deadline:
                with lock:
                    last = poses[-1][1] if poses else None
                if last and abs(last["vx"]) + abs(last["wz"]) > 1e-3:
                    break
                time.sleep(0.05)
            container = stack.run("ps", "-q", "controller").stdout.strip()
            subprocess.run(["docker", "kill", container], check=True, capture_output=True)
            t_kill = time.monotonic()
            time.sleep(2)
            sub.undeclare()
    finally:
        t_down = time.monotonic()
        stack.run("down", "-v", "-t", "3", check=False)
        down_s = time.monotonic() - t_down
    with lock:
        moving = [t - t_kill for t, p in poses
                  if t > t_kill and abs(p["vx"]) + abs(p["vy"]) + abs(p["wz"]) > 1e-3]
    return {"up_to_first_scan_s": round(first_scan[0] - t_up, 2) if first_scan else None,
            "controller_kill_to_stop_s": round(max(moving), 3) if moving else 0.0,
            "down_s": round(down_s, 2)}


def campaign_seconds(tmp: Path, workers: int, trials: int) -> float:
    """A campaign of ``trials`` 180 s trials submitted from this host to the ``cluster``
    profile with ``workers`` worker containers (started and registered beforehand)."""
    from distributed import Client

    from services.trials.campaign import run_campaign
    from services.trials.spec import CampaignSpec
    port, scheduler = free_port(), free_port()
    stack = Stack(f"zcc{port}", port, tmp / f"camp{workers}",
                  ZENCOMP_SCHEDULER_PORT=str(scheduler), ZENCOMP_DASHBOARD_PORT=str(free_port()))
    address = f"tcp://127.0.0.1:{scheduler}"
    spec = CampaignSpec(worlds=("simple", "box1", "box2"), presets=("final",),
                        trials=trials // 3, seed=1)
    try:
        stack.run("--profile", "cluster", "up", "-d", "--scale", f"worker={workers}",
                  "scheduler", "worker", timeout_s=300)
        with Client(address, timeout=60) as client:
            client.wait_for_workers(workers, timeout=120)
        t0 = time.monotonic()
        run_campaign(spec, tmp / f"results{workers}", cluster=address, stream=io.StringIO())
        return round(time.monotonic() - t0, 1)
    finally:
        stack.run("--profile", "cluster", "down", "-v", "-t", "3", check=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=12, help="campaign size (multiple of 3)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    image = build_image()
    size = json.loads(subprocess.run(["docker", "image", "inspect", image], check=True,
                                     capture_output=True, text=True).stdout)[0]["Size"]
    with tempfile.TemporaryDirectory() as tmp:
        results = {"image": image, "image_size_mb": round(size / 1e6),
                   **live_figures(Path(tmp))}
        for workers in (1, 2):
            results[f"campaign_{args.trials}_trials_{workers}_worker_s"] = \
                campaign_seconds(Path(tmp), workers, args.trials)
    results["speedup_2_vs_1"] = round(results[f"campaign_{args.trials}_trials_1_worker_s"]
                                      / results[f"campaign_{args.trials}_trials_2_worker_s"], 2)
    emit("compose", results, args.out)


if __name__ == "__main__":
    main()
