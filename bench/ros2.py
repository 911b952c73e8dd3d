"""The ROS 2 bridge's cost: source key -> ROS 2 topic latency, its CPU, and /cmd_vel's reach.

Starts a real router, sim, LiDAR, camera, localiser and the ROS 2 bridge as processes; a
plain Zenoh client on the router timestamps each source message (``odom``, ``sim/pose``,
``lidar/scan``, ``sim/clock``, ``localiser/pose``) and the ROS 2 message made from it on
arrival, and pairs them by sim time (the ROS 2 header's stamp, read from the CDR bytes).
Both hops pass the same router, so the figure is the bridge's own work plus one hop.

Beside the bridge runs a relay of the same shape with no work in it (``--relay``: a
Python process whose subscriber callbacks wake a loop that puts each payload unchanged
on ``bench/relay/<leaf>``): its figures are what one Python hop costs on this machine
under the same load, so the bridge's own share is the difference.

The bridge's CPU is its process's user + system time over the window, from /proc. At the
end, ``/cmd_vel`` is timed: from a Twist put by the client to the first ``sim/pose`` that
moves, over several starts from standstill.
"""

from __future__ import annotations

import argparse
import math
import os
import queue
import struct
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
from shared.ros2.convert import store, to_cdr, type_hash  # noqa: E402
from shared.ros2.names import data_key  # noqa: E402

PAIRS = {  # source leaf -> (ROS 2 topic, type)
    "odom": ("odom", "nav_msgs/msg/Odometry"),
    "sim/pose": ("ground_truth/pose", "geometry_msgs/msg/PoseStamped"),
    "lidar/scan": ("scan", "sensor_msgs/msg/LaserScan"),
    "sim/clock": ("clock", "rosgraph_msgs/msg/Clock"),
    "localiser/pose": ("localiser/pose", "geometry_msgs/msg/PoseWithCovarianceStamped"),
}
TWIST = "geometry_msgs/msg/Twist"
STARTS = 10  # /cmd_vel starts from standstill


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def relay(endpoint: str) -> None:
    """The no-work twin of the bridge: callbacks queue, a loop puts each payload again."""
    waiting: queue.SimpleQueue = queue.SimpleQueue()
    with zenoh.open(client_config(endpoint)) as session:
        pubs = {leaf: session.declare_publisher(f"bench/relay/{leaf}") for leaf in PAIRS}
        subs = [session.declare_subscriber(f"robot/r0/{leaf}", lambda s, leaf=leaf: waiting.put(
            (leaf, s.payload.to_bytes()))) for leaf in PAIRS]
        try:
            while True:
                leaf, payload = waiting.get()
                pubs[leaf].put(payload)
        except KeyboardInterrupt:
            pass
        for sub in subs:
            sub.undeclare()


def stamp_of_cdr(payload: bytes) -> float:
    sec, nsec = struct.unpack_from("<iI", payload, 4)  # the header's stamp, after the CDR header
    return round(sec + nsec * 1e-9, 6)


class Timings:
    """Arrival times of the source messages and of what the bridge and the relay made."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.source_at: dict[tuple[str, float], float] = {}
        self.arrived: dict[str, dict[tuple[str, float], float]] = {"ros2": {}, "relay": {}}
        self.lags = {side: {leaf: [] for leaf in PAIRS} for side in ("ros2", "relay")}
        self.counts = {side: dict.fromkeys(PAIRS, 0) for side in ("source", "ros2", "relay")}
        self.poses: list[tuple[float, float]] = []  # (arrival, speed) of every sim/pose

    def on_source(self, leaf: str, side: str = "source"):
        def on(sample: zenoh.Sample) -> None:
            now = time.perf_counter()
            data = msgpack.unpackb(sample.payload.to_bytes())
            t = round(data["t"], 6)
            with self.lock:
                self.counts[side][leaf] += 1
                if side == "source":
                    self.source_at[(leaf, t)] = now
                    if leaf == "sim/pose":
                        self.poses.append((now, math.hypot(data["vx"], data["vy"])))
            if side == "relay":
                self._pair("relay", leaf, t, now)
        return on

    def on_ros(self, leaf: str):
        def on(sample: zenoh.Sample) -> None:
            now = time.perf_counter()
            t = stamp_of_cdr(sample.payload.to_bytes())
            with self.lock:
                self.counts["ros2"][leaf] += 1
            self._pair("ros2", leaf, t, now)
        return on

    def _pair(self, side: str, leaf: str, t: float, now: float) -> None:
        with self.lock:
            self.arrived[side][(leaf, t)] = now
            if (at := self.source_at.get((leaf, t))) is not None:
                self.lags[side][leaf].append((now - at) * 1e3)

    def reset(self) -> None:
        with self.lock:
            for side in self.lags.values():
                for values in side.values():
                    values.clear()
            for side in self.counts.values():
                side.update(dict.fromkeys(side, 0))
            for side in self.arrived.values():
                side.clear()

    def over_relay(self) -> dict[str, list[float]]:
        """Per message: how much later the bridge's ROS 2 message came than the relay's copy."""
        ros, relayed = self.arrived["ros2"], self.arrived["relay"]
        out: dict[str, list[float]] = {leaf: [] for leaf in PAIRS}
        for (leaf, t), at in ros.items():
            if (other := relayed.get((leaf, t))) is not None:
                out[leaf].append((at - other) * 1e3)
        return out


def cmd_vel_reach(session: zenoh.Session, timings: Timings) -> dict:
    """From a /cmd_vel Twist put to the first sim/pose that moves, from standstill."""
    types = store().types
    key = data_key(0, "cmd_vel", TWIST, type_hash(TWIST))

    def twist(vx: float) -> bytes:
        v3 = types["geometry_msgs/msg/Vector3"]
        return to_cdr(types[TWIST](linear=v3(x=vx, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0,
                                                                               z=0.0)), TWIST)

    seq, reach = 0, []
    for _ in range(STARTS):
        for go in (False, True):
            t0 = time.perf_counter()
            deadline = t0 + 3.0
            while time.perf_counter() < deadline:
                seq += 1
                session.put(key, twist(0.3 if go else 0.0), attachment=struct.pack(
                    "<qqB16s", seq, time.time_ns(), 16, b"bench-ros2-gid!!"))
                time.sleep(0.02)
                with timings.lock:
                    moving = [at for at, speed in timings.poses if at > t0 and speed > 0.05]
                    still = [at for at, speed in timings.poses if at > t0 and speed < 0.005]
                if go and moving:
                    reach.append((moving[0] - t0) * 1e3)
                    break
                if not go and len(still) > 5:
                    break
    return {"starts": STARTS, "moved": len(reach), **latency_stats(reach)}


LOAD = ("lidar", "camera", "localiser")  # besides the router, the sim and the bridge


def measure(world: str, seconds: float, load: tuple[str, ...] = LOAD) -> dict:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ["--connect", endpoint, "--world", world]
    cmds = [["router", "--listen", endpoint], ["sim", *common],
            *([name, *common, *(["--initial=start"] if name == "localiser" else [])]
              for name in load), ["ros2", *common]]
    timings = Timings()
    with running([*(service(*c) for c in cmds), [sys.executable, __file__, "--relay",
                                                 endpoint]]) as procs:
        bridge = procs[-2].pid
        with zenoh.open(client_config(endpoint)) as session:
            subs = [session.declare_subscriber(f"robot/r0/{leaf}", timings.on_source(leaf))
                    for leaf in PAIRS]
            subs += [session.declare_subscriber(f"bench/relay/{leaf}",
                                                timings.on_source(leaf, "relay"))
                     for leaf in PAIRS]
            subs += [session.declare_subscriber(data_key(0, topic, ros_type,
                                                         type_hash(ros_type)),
                                                timings.on_ros(leaf))
                     for leaf, (topic, ros_type) in PAIRS.items()]
            deadline = time.monotonic() + 60
            last = "localiser/pose" if "localiser" in load else "sim/pose"
            while not timings.lags["ros2"][last] and time.monotonic() < deadline:
                time.sleep(0.1)
            time.sleep(2.0)  # past every service's start-up
            timings.reset()
            cpu0, wall0 = cpu_s(bridge), time.monotonic()
            time.sleep(seconds)
            cpu1, wall1 = cpu_s(bridge), time.monotonic()
            reach = cmd_vel_reach(session, timings)
            for sub in subs:
                sub.undeclare()
    with timings.lock:
        counts = timings.counts
        return {"world": world, "services": ["router", "sim", *load, "ros2"],
                "wall_s": round(wall1 - wall0, 2),
                "bridge_cpu_pct_of_one_core": round(100 * (cpu1 - cpu0) / (wall1 - wall0), 1),
                "latency": {leaf: latency_stats(v) for leaf, v in timings.lags["ros2"].items()},
                "relay_latency": {leaf: latency_stats(v)
                                  for leaf, v in timings.lags["relay"].items()},
                "bridge_after_relay": {leaf: latency_stats(v)
                                       for leaf, v in timings.over_relay().items()},
                "delivered_pct": {leaf: round(100 * counts["ros2"][leaf] / max(1, n), 1)
                                  for leaf, n in counts["source"].items()},
                "cmd_vel_to_motion": reach}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=30.0, help="wall seconds to sample")
    parser.add_argument("--world", default="box1")
    parser.add_argument("--out", default=None)
    parser.add_argument("--load", default=",".join(LOAD),
                        help="services run beside the router, the sim and the bridge")
    parser.add_argument("--relay", default="", metavar="ENDPOINT", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.relay:
        relay(args.relay)
        return
    load = tuple(n for n in args.load.split(",") if n)
    emit("ros2_bridge", measure(args.world, args.seconds, load), args.out)


if __name__ == "__main__":
    main()
