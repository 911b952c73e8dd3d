"""Floods every zencomp key with malformed payloads, using only ``zenoh`` and ``msgpack``.

Run it against a live stack (``zencomp up``); it then checks that every service
that held a liveliness token before still holds it and that poses and scans still
flow, and prints a JSON report (with the services' own malformed counts, read from
their ``status`` keys). Exit 0 when everything survived.

    python bench/fuzz_bus.py --connect tcp/127.0.0.1:7447 --per-key 10000
"""

import argparse
import json
import math
import random
import sys
import threading
import time

import msgpack
import zenoh

KEYS = ["sim/clock", "sim/pose", "sim/contact", "odom", "lidar/scan", "cmd/auto",
        "cmd/teleop", "cmd/estop", "controller/state", "controller/markers", "coverage/stats",
        "camera/image", "localiser/pose", "localiser/features", "sync/trial"]
FIELDS = ["t", "seq", "v", "x", "y", "yaw", "vx", "vy", "wz", "n", "points", "layers",
          "range_max", "width", "height", "encoding", "data", "engaged", "count", "state",
          "speed", "run", "labels", "segments", "lines", "corners", "model", "pairs"]
OVERSIZED_BYTES = 5 * 1024 * 1024  # above the services' 4 MiB limit
KINDS = ("garbage", "scalar", "missing", "wrong_types", "nan_inf", "counts", "ragged",
         "nested", "future_version", "oversized")


def nested(depth):
    value = []
    for _ in range(depth):
        value = [value]
    return value


def wrong(rng):
    return rng.choice([None, True, "x" * rng.randint(0, 9), [1, 2], {"a": 1}, b"\x00",
                       2**63 - 1, -2**63, 1e308, -0.0])


def payload(kind, rng):
    """One malformed payload of the given kind."""
    if kind == "garbage":
        return bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 200)))
    if kind == "scalar":
        return msgpack.packb(rng.choice([1, "pose", [1, 2, 3], None, 3.5]))
    if kind == "missing":
        return msgpack.packb({"v": 1, "t": 1.0})
    if kind == "wrong_types":
        return msgpack.packb({f: wrong(rng) for f in FIELDS}, use_bin_type=True)
    if kind == "nan_inf":
        return msgpack.packb({f: rng.choice([math.nan, math.inf, -math.inf]) for f in FIELDS})
    if kind == "counts":
        return msgpack.packb({"v": 1, "t": 1.0, "n": rng.choice([-1, 2**63 - 1, 10**9]),
                              "points": b"\x00" * 12, "layers": -3, "range_max": 1.0,
                              "count": -rng.randint(1, 10**6)}, use_bin_type=True)
    if kind == "ragged":
        return msgpack.packb({"v": 1, "t": 1.0, "n": 1, "points": b"\x00" * 13, "layers": 1,
                              "range_max": 1.0}, use_bin_type=True)
    if kind == "nested":
        return msgpack.packb({"v": 1, "t": nested(rng.randint(50, 400))})
    if kind == "future_version":
        return msgpack.packb({"v": 99, "t": 1.0, **{f: 0.0 for f in FIELDS[3:9]}})
    return b"\x00" * OVERSIZED_BYTES


def alive(session, robot):
    return sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in
                  session.liveliness().get(f"zencomp/alive/{robot}/*", timeout=2.0)
                  if r.ok is not None)


def flowing(session, robot, seconds):
    """How many poses and scans arrive in ``seconds``."""
    seen = {"sim/pose": 0, "lidar/scan": 0}
    lock = threading.Lock()

    def count(sample):
        leaf = "/".join(str(sample.key_expr).split("/")[2:])
        with lock:
            seen[leaf] = seen.get(leaf, 0) + 1

    subs = [session.declare_subscriber(f"robot/{robot}/{k}", count) for k in seen]
    time.sleep(seconds)
    for sub in subs:
        sub.undeclare()
    return seen


def statuses(session, robot, seconds):
    got = {}

    def keep(sample):
        data = msgpack.unpackb(sample.payload.to_bytes())
        got[data["service"]] = {k: data[k] for k in ("malformed", "dropped", "oversized")}

    sub = session.declare_subscriber(f"robot/{robot}/*/status", keep)
    time.sleep(seconds)
    sub.undeclare()
    return got


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447")
    parser.add_argument("--robot", default="r0")
    parser.add_argument("--per-key", type=int, default=10000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--oversized-every", type=int, default=2000,
                        help="one oversized payload per this many (they are 5 MiB each)")
    args = parser.parse_args()
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "10000")
    rng = random.Random(args.seed)
    with zenoh.open(conf) as session:
        before = alive(session, args.robot)
        pubs = {k: session.declare_publisher(f"robot/{args.robot}/{k}") for k in KEYS}
        sent = dict.fromkeys(KINDS, 0)
        t0 = time.monotonic()
        for i in range(args.per_key):
            kind = ("oversized" if args.oversized_every and i % args.oversized_every == 0
                    else KINDS[i % (len(KINDS) - 1)])
            for pub in pubs.values():
                pub.put(payload(kind, rng))
                sent[kind] += 1
        fuzz_s = time.monotonic() - t0
        time.sleep(2.0)  # let the services chew
        after = alive(session, args.robot)
        flow = flowing(session, args.robot, 2.0)
        counts = statuses(session, args.robot, 1.5)
        for pub in pubs.values():
            pub.undeclare()
    report = {"keys": len(KEYS), "per_key": args.per_key, "sent": sum(sent.values()),
              "by_kind": sent, "fuzz_s": round(fuzz_s, 2), "alive_before": before,
              "alive_after": after, "flow_after_2s": flow, "service_counts": counts}
    ok = before == after and bool(before) and flow["sim/pose"] > 0 and flow["lidar/scan"] > 0
    report["survived"] = ok
    print(json.dumps(report, indent=2))
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
