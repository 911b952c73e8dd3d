"""Recovery times under ``zencomp up`` (a bare robot, real processes, SIGKILL):

* a service (the LiDAR) killed: until its next scan arrives;
* the router killed: until poses arrive again through the restarted router;
* a teleop publisher killed while driving: until the robot starts braking (its
  liveliness token vanishes; the base's timeout would take 0.5 s).
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import emit  # noqa: E402
from tests.test_recovery import Stack, driver  # noqa: E402


def first_after(stack: Stack, t: float, pick=lambda p: True) -> float | None:
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        hit = next((s for s, p in stack.since(t) if pick(p)), None)
        if hit is not None:
            return hit - t
        time.sleep(0.005)
    return None


def scans_after(stack: Stack, t: float) -> float | None:
    got: list[float] = []
    sub = stack.session.declare_subscriber("robot/r0/lidar/scan",
                                           lambda s: got.append(time.monotonic()))
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not [g for g in got if g > t + 0.05]:
        time.sleep(0.005)
    sub.undeclare()
    later = [g for g in got if g > t + 0.05]
    return later[0] - t if later else None


def measure(rounds: int) -> dict:
    out: dict[str, list[float]] = {"lidar_killed_to_next_scan_s": [],
                                   "router_killed_to_next_pose_s": [],
                                   "publisher_killed_to_braking_s": []}
    for _ in range(rounds):
        stack = Stack()
        try:
            drive = driver(stack.endpoint, 0.5)
            stack.wait_moving()
            time.sleep(0.5)
            drive.kill()
            killed = time.monotonic()
            out["publisher_killed_to_braking_s"].append(
                first_after(stack, killed, lambda p: p["vx"] < 0.45))
            time.sleep(1.0)
            os.kill(stack.pid("lidar"), signal.SIGKILL)
            out["lidar_killed_to_next_scan_s"].append(scans_after(stack, time.monotonic()))
            time.sleep(1.0)
            os.kill(stack.pid("router"), signal.SIGKILL)
            killed = time.monotonic()
            out["router_killed_to_next_pose_s"].append(first_after(stack, killed + 0.05))
        finally:
            stack.close()
    return {k: {"runs": [round(v, 3) if v is not None else None for v in vs],
                "median": round(statistics.median([v for v in vs if v is not None]), 3),
                "max": round(max(v for v in vs if v is not None), 3)}
            for k, vs in out.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    emit("recovery", measure(args.rounds), args.out)


if __name__ == "__main__":
    main()
