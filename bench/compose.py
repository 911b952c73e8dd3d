"""The Docker deployment: image size, compose up -> first scan on the host, controller kill
-> robot stopped, compose down, and campaign wall time with 1 and 2 scaled runners.

Needs a Docker engine; builds the image with .ci/base-image.sh (no registry needed).
"""

from __future__ import annotations

import argparse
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
        stack.run("down", "-t", "3", check=False)
        down_s = time.monotonic() - t_down
    with lock:
        moving = [t - t_kill for t, p in poses
                  if t > t_kill and abs(p["vx"]) + abs(p["vy"]) + abs(p["wz"]) > 1e-3]
    return {"up_to_first_scan_s": round(first_scan[0] - t_up, 2) if first_scan else None,
            "controller_kill_to_stop_s": round(max(moving), 3) if moving else 0.0,
            "down_s": round(down_s, 2)}


def campaign_seconds(tmp: Path, runners: int, trials: int, attached: bool) -> float:
    port = free_port()
    stack = Stack(f"zcc{port}", port, tmp / f"camp{runners}", ZENCOMP_CAMPAIGN="bench",
                  ZENCOMP_CAMPAIGN_WORLDS="simple,box1,box2",
                  ZENCOMP_CAMPAIGN_TRIALS=str(trials // 3), ZENCOMP_DURATION="180")
    stack.run("--profile", "trials", "up", "--no-start", "--scale", f"runner={runners}",
              "router", "runner", "campaign")
    t0 = time.monotonic()
    try:
        if attached:
            stack.run("--profile", "trials", "up", "--scale", f"runner={runners}",
                      "--exit-code-from", "campaign", "router", "runner", "campaign",
                      timeout_s=1800)
        else:  # detached: no compose process relaying logs while the trials run
            stack.run("--profile", "trials", "up", "-d", "--scale", f"runner={runners}",
                      "router", "runner", "campaign")
            container = stack.run("--profile", "trials", "ps", "-q", "campaign").stdout.strip()
            subprocess.run(["docker", "wait", container], check=True, capture_output=True,
                           timeout=1800)
        return round(time.monotonic() - t0, 1)
    finally:
        stack.run("--profile", "trials", "down", "-t", "3", check=False)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=12, help="campaign size (multiple of 3)")
    parser.add_argument("--detached", action="store_true",
                        help="time `up -d` + `docker wait` instead of an attached `up`")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    image = build_image()
    size = json.loads(subprocess.run(["docker", "image", "inspect", image], check=True,
                                     capture_output=True, text=True).stdout)[0]["Size"]
    with tempfile.TemporaryDirectory() as tmp:
        results = {"image": image, "image_size_mb": round(size / 1e6),
                   "campaign_mode": "detached" if args.detached else "attached",
                   **live_figures(Path(tmp))}
        for runners in (1, 2):
            results[f"campaign_{args.trials}_trials_{runners}_runner_s"] = \
                campaign_seconds(Path(tmp), runners, args.trials, not args.detached)
    results["speedup_2_vs_1"] = round(results[f"campaign_{args.trials}_trials_1_runner_s"]
                                      / results[f"campaign_{args.trials}_trials_2_runner_s"], 2)
    emit("compose", results, args.out)


if __name__ == "__main__":
    main()
