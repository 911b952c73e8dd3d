"""Live latency through the router: a pose arriving at a subscriber -> the scan cast from it.

Starts a real router, sim and LiDAR as separate processes (as ``zencomp up`` does);
a plain Zenoh subscriber timestamps each pose and each scan on arrival and pairs them
by sim time ``t``.
"""

from __future__ import annotations

import argparse
import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import emit, percentile  # noqa: E402


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=30.0, help="wall seconds to sample")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cmds = [["router", "--listen", endpoint],
            ["sim", "--connect", endpoint, "--world", "box2"],
            ["lidar", "--connect", endpoint, "--world", "box2"]]
    procs = [subprocess.Popen([sys.executable, "-m", f"services.{c[0]}", *c[1:]], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for c in cmds]
    pose_at: dict[float, float] = {}
    latencies_ms: list[float] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        now = time.perf_counter()
        data = msgpack.unpackb(sample.payload.to_bytes())
        with lock:
            if str(sample.key_expr).endswith("sim/pose"):
                pose_at[data["t"]] = now
            elif data["t"] in pose_at:
                latencies_ms.append((now - pose_at[data["t"]]) * 1e3)

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "-1")
    try:
        with zenoh.open(conf) as session:
            subs = [session.declare_subscriber(k, on_sample)
                    for k in ("robot/r0/sim/pose", "robot/r0/lidar/scan")]
            deadline = time.monotonic() + 30
            while not latencies_ms and time.monotonic() < deadline:
                time.sleep(0.1)
            with lock:
                latencies_ms.clear()
            time.sleep(args.seconds)
            for sub in subs:
                sub.undeclare()
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=10)
    with lock:
        values = list(latencies_ms)
    emit("latency_pose_to_scan", {
        "scans": len(values), "wall_s": args.seconds, "world": "box2",
        "p50_ms": round(percentile(values, 50), 3), "p99_ms": round(percentile(values, 99), 3),
        "max_ms": round(max(values), 3)}, args.out)


if __name__ == "__main__":
    main()
