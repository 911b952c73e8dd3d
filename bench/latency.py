"""Live latency through the router: pose published -> scan cast from it -> the command.

Starts a real router, sim, LiDAR and controller as separate processes (as ``zencomp
up`` does); a plain Zenoh client on the router timestamps every pose, scan and
``cmd/auto`` on arrival and pairs them by sim time ``t`` (the scan and the command
carry the pose's). The client hears each command when the sim does: both are one hop
from the router. ``--compare`` also runs the LiDAR with PyBullet's ray test.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import msgpack
import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import (  # noqa: E402
    client_config,
    emit,
    free_port,
    latency_stats,
    running,
    service,
)

KEYS = {"robot/r0/sim/pose": "pose", "robot/r0/lidar/scan": "scan",
        "robot/r0/cmd/auto": "command"}


def measure(world: str, seconds: float, caster: str) -> dict:
    """Pose -> scan and pose -> command latencies with the given LiDAR caster."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ["--connect", endpoint, "--world", world]
    cmds = [["router", "--listen", endpoint], ["sim", *common],
            ["lidar", *common, "--caster", caster], ["controller", *common]]
    pose_at: dict[float, float] = {}
    got: dict[str, list[float]] = {"scan": [], "command": []}
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.perf_counter()
        kind = KEYS[str(sample.key_expr)]
        t = msgpack.unpackb(sample.payload.to_bytes())["t"]
        with lock:
            if kind == "pose":
                pose_at[t] = now
            elif t in pose_at:
                got[kind].append((now - pose_at[t]) * 1e3)

    with running([service(*c) for c in cmds]), zenoh.open(client_config(endpoint)) as session:
        subs = [session.declare_subscriber(k, on_sample) for k in KEYS]
        deadline = time.monotonic() + 60
        while not got["command"] and time.monotonic() < deadline:
            time.sleep(0.1)
        time.sleep(2.0)  # past every service's start-up
        with lock:
            for values in got.values():
                values.clear()
        time.sleep(seconds)
        for sub in subs:
            sub.undeclare()
    with lock:
        return {"caster": caster, "pose_to_scan": latency_stats(got["scan"]),
                "pose_to_command": latency_stats(got["command"])}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=30.0, help="wall seconds to sample")
    parser.add_argument("--world", default="box2")
    parser.add_argument("--compare", action="store_true",
                        help="also measure with the LiDAR on PyBullet's ray test")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    casters = ["pybullet", "boxes"] if args.compare else ["boxes"]
    rows = [measure(args.world, args.seconds, c) for c in casters]
    emit("latency_loop", {"world": args.world, "wall_s": args.seconds, "rows": rows},
         args.out)


if __name__ == "__main__":
    main()
