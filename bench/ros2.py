"""The ROS 2 bridge's cost: source key -> ROS 2 topic latency, and its CPU.

Starts a real router, sim, LiDAR, localiser and the ROS 2 bridge as processes; a plain
Zenoh client on the router timestamps each source message (``odom``, ``sim/pose``,
``lidar/scan``, ``sim/clock``, ``localiser/pose``) and the ROS 2 message made from it on
arrival, and pairs them by sim time (the ROS 2 header's stamp, read from the CDR bytes).
Both hops pass the same router, so the figure is the bridge's own work plus one hop.
The bridge's CPU is its process's user + system time over the window, from /proc.
"""

from __future__ import annotations

import argparse
import os
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgpack
import zenoh

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import client_config, emit, free_port, latency_stats  # noqa: E402
from shared.ros2.convert import type_hash  # noqa: E402
from shared.ros2.names import data_key  # noqa: E402

PAIRS = {  # source leaf -> (ROS 2 topic, type)
    "odom": ("odom", "nav_msgs/msg/Odometry"),
    "sim/pose": ("ground_truth/pose", "geometry_msgs/msg/PoseStamped"),
    "lidar/scan": ("scan", "sensor_msgs/msg/LaserScan"),
    "sim/clock": ("clock", "rosgraph_msgs/msg/Clock"),
    "localiser/pose": ("localiser/pose", "geometry_msgs/msg/PoseWithCovarianceStamped"),
}




def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")



def measure(world: str, seconds: float) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ["--connect", endpoint, "--world", world]
    cmds = [["router", "--listen", endpoint], ["sim", *common], ["lidar", *common],
            ["localiser", *common, "--initial=start"], ["ros2", *common]]
    procs = [subprocess.Popen([sys.executable, "-m", f"services.{c[0]}", *c[1:]], cwd=ROOT,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for c in cmds]
    source_at: dict[tuple[str, float], float] = {}
    lags: dict[str, list[float]] = {leaf: [] for leaf in PAIRS}
    counts = {"source": dict.fromkeys(PAIRS, 0), "ros2": dict.fromkeys(PAIRS, 0)}
    lock = threading.Lock()

    def on_source(leaf: str):
        def on(sample: zenoh.Sample) -> None:
            now = time.perf_counter()
            t = round(msgpack.unpackb(sample.payload.to_bytes())["t"], 6)
            with lock:
                source_at[(leaf, t)] = now
                counts["source"][leaf] += 1
        return on

    def on_ros(leaf: str):
        def on(sample: zenoh.Sample) -> None:
            now = time.perf_counter()
            sec, nsec = struct.unpack_from("<iI", sample.payload.to_bytes(), 4)  # header stamp
            t = round(sec + nsec * 1e-9, 6)
            with lock:
                counts["ros2"][leaf] += 1
                if (leaf, t) in source_at:
                    lags[leaf].append((now - source_at.pop((leaf, t))) * 1e3)
        return on

    try:
        with zenoh.open(client_config(endpoint)) as session:
            subs = [session.declare_subscriber(f"robot/r0/{leaf}", on_source(leaf))
                    for leaf in PAIRS]
            subs += [session.declare_subscriber(data_key(0, topic, ros_type,
                                                         type_hash(ros_type)), on_ros(leaf))
                     for leaf, (topic, ros_type) in PAIRS.items()]
            deadline = time.monotonic() + 60
            while not lags["localiser/pose"] and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(2.0)  # past every service's start-up
            with lock:
                for values in lags.values():
                    values.clear()
                for side in counts.values():
                    side.update(dict.fromkeys(side, 0))
            cpu0, wall0 = cpu_s(procs[-1].pid), time.monotonic()
            time.sleep(seconds)
            cpu1, wall1 = cpu_s(procs[-1].pid), time.monotonic()
            for sub in subs:
                sub.undeclare()
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(timeout=10)
    with lock:
        return {"world": world, "wall_s": round(wall1 - wall0, 2),
                "bridge_cpu_pct_of_one_core": round(100 * (cpu1 - cpu0) / (wall1 - wall0), 1),
                "latency": {leaf: latency_stats(v) for leaf, v in lags.items()},
                "delivered_pct": {leaf: round(100 * counts["ros2"][leaf] / max(1, n), 1)
                                  for leaf, n in counts["source"].items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=30.0, help="wall seconds to sample")
    parser.add_argument("--world", default="box1")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    emit("ros2_bridge", measure(args.world, args.seconds), args.out)


if __name__ == "__main__":
    main()
