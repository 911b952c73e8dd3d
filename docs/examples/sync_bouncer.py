"""A controller for synchronous trials that uses only ``zenoh`` and ``msgpack``.

It drives forward and turns on the spot while something is closer than 0.7 m
ahead. Start it, then the trial (see docs/sync-trials.md):

    python docs/examples/sync_bouncer.py --connect tcp/127.0.0.1:7447
    zencomp trial --sync --task coverage --world box1 --connect tcp/127.0.0.1:7447
"""

import argparse
import json
import math
import queue
import signal
import struct

import msgpack
import zenoh


def decide(points):
    """(vx, vy, wz) from the scan's points, each (x, y, z) in metres, robot frame."""
    ahead = [math.hypot(x, y) for x, y, _ in points if x > 0 and abs(y) < 0.3]
    nearest = min(ahead, default=math.inf)
    return (0.0, 0.0, 1.0) if nearest < 0.7 else (0.5, 0.0, 0.0)


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447")
    parser.add_argument("--robot", default="r0")
    args = parser.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "-1")  # wait for the router, however long

    def stop(*_):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, stop)
    scans = queue.Queue()
    prefix = f"robot/{args.robot}"
    with zenoh.open(conf) as session:
        # 1. subscribe, 2. then show up: the trial starts once it sees the token
        sub = session.declare_subscriber(f"{prefix}/lidar/scan",
                                         lambda s: scans.put(s.payload.to_bytes()))
        token = session.liveliness().declare_token(f"zencomp/alive/{args.robot}/controller")
        pub = session.declare_publisher(f"{prefix}/cmd/auto")
        seq = 0
        try:
            while True:
                try:
                    scan = msgpack.unpackb(scans.get(timeout=0.5))
                except queue.Empty:
                    continue
                points = list(struct.iter_unpack("<3f", scan["points"]))
                vx, vy, wz = decide(points)
                # 3. answer each scan once, with the scan's own t
                pub.put(msgpack.packb({"v": 1, "t": scan["t"], "seq": seq,
                                       "vx": vx, "vy": vy, "wz": wz}))
                seq += 1
        except KeyboardInterrupt:
            pass
        finally:
            token.undeclare()
            sub.undeclare()


if __name__ == "__main__":
    main()
