"""Hostile input on the ROS 2 side, as an outside ROS 2 client would send it: only ``zenoh``.

Finds the bridge's ``/cmd_vel`` subscriptions from its rmw_zenoh liveliness tokens (their
names, types and type hashes, as ``ros2 topic info`` would), then floods those keys with
samples that each break one rule: no attachment, an attachment of the wrong length,
another type hash or type, a bad CDR header, truncated or random CDR, a string length
far past the payload, velocities that are not finite or outside the limits, payloads
past the bridge's size limit. None is a usable command, so the robot must not be driven
by any of them: the bridge must count every one (``malformed``, or ``dropped`` when its
queue was full), relay none to ``cmd/teleop``, log no error and keep its tokens.

    python bench/fuzz_ros2.py --connect tcp/127.0.0.1:7447 --per-kind 2000
"""

import argparse
import json
import math
import random
import struct
import sys
import threading
import time
from pathlib import Path

import msgpack
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fuzz_bus import TABLE, client_config, contract  # noqa: E402

CDR_LE = b"\x00\x01\x00\x00"  # the encapsulation header of little-endian plain CDR
KINDS = ("no_attachment", "short_attachment", "long_attachment", "other_hash", "other_type",
         "bad_header", "truncated", "random", "string_length", "non_finite", "outside",
         "oversized")


def twist(vx, vy=0.0, wz=0.0):
    return CDR_LE + struct.pack("<6d", vx, vy, 0.0, 0.0, 0.0, wz)


def twist_stamped(vx, frame=b"fuzz", length=None):
    name = frame + b"\x00"
    head = struct.pack("<iII", 0, 0, len(name) if length is None else length) + name
    head += b"\x00" * (-len(head) % 8)  # the doubles start 8-aligned after the header
    return CDR_LE + head + struct.pack("<6d", vx, 0.0, 0.0, 0.0, 0.0, 0.0)


def attachment(seq):
    return struct.pack("<qqB16s", seq, time.time_ns(), 16, b"fuzz-ros2-client")


def unusable(rng):
    """A velocity no command may carry: not finite, or far past the limits."""
    return rng.choice([math.nan, math.inf, -math.inf, 1e9, -1e300])


def sample(kind, keys, rng, seq):
    """(key, payload, attachment) of one hostile ``kind``; never a usable command."""
    twist_key, stamped_key = keys["geometry_msgs::msg::dds_::Twist_"], \
        keys["geometry_msgs::msg::dds_::TwistStamped_"]
    bad = twist(unusable(rng))
    if kind == "no_attachment":
        return twist_key, bad, None
    if kind == "short_attachment":
        return twist_key, bad, attachment(seq)[:rng.randint(0, 32)]
    if kind == "long_attachment":
        return twist_key, bad, attachment(seq) + b"\x00" * rng.randint(1, 64)
    if kind == "other_hash":
        base = twist_key.rsplit("/", 1)[0]
        return f"{base}/RIHS01_{rng.getrandbits(256):064x}", bad, attachment(seq)
    if kind == "other_type":  # a Twist on the TwistStamped key and back
        return (stamped_key, bad, attachment(seq)) if rng.random() < 0.5 else \
            (twist_key, twist_stamped(unusable(rng)), attachment(seq))
    if kind == "bad_header":
        return twist_key, bytes([rng.getrandbits(8) | 2, 0xff, 0, 0]) + bad[4:], attachment(seq)
    if kind == "truncated":
        raw = twist_stamped(unusable(rng)) if rng.random() < 0.5 else bad
        return rng.choice([twist_key, stamped_key]), raw[:rng.randint(0, len(raw) - 1)], \
            attachment(seq)
    if kind == "random":
        return rng.choice([twist_key, stamped_key]), bytes(
            rng.getrandbits(8) for _ in range(rng.randint(0, 120))), attachment(seq)
    if kind == "string_length":
        return stamped_key, twist_stamped(unusable(rng), length=rng.choice(
            [2**32 - 1, 2**31, 10**6, 0])), attachment(seq)
    if kind == "non_finite":
        return twist_key, twist(0.1, rng.choice([math.nan, math.inf]), 0.0), attachment(seq)
    if kind == "outside":
        return twist_key, twist(0.1, 0.0, rng.choice([50.0, -1e6])), attachment(seq)
    return twist_key, bad + b"\x00" * rng.choice([5000, 70_000, 1_100_000]), attachment(seq)


def cmd_vel_keys(session, domain):
    """{DDS type: data key} of every ``/cmd_vel`` subscription the bridge announces."""
    found = {}
    for reply in session.liveliness().get(f"@ros2_lv/{domain}/**", timeout=3.0):
        if reply.ok is None:
            continue
        parts = str(reply.ok.key_expr).split("/")
        if len(parts) > 11 and parts[5] == "MS" and parts[9].endswith("cmd_vel"):
            topic = parts[9].replace("%", "/").strip("/")
            found[parts[10]] = f"{domain}/{topic}/{parts[10]}/{parts[11]}"
    return found


class Watch:
    """The bridge's status counters, and any usable command on ``cmd/teleop`` (each
    velocity a float inside the key table's range; other fuzzers' payloads never are)."""

    def __init__(self, session, robot):
        self.lock, self.status, self.relayed = threading.Lock(), None, 0
        self.limits = {f: (lo, hi) for f, _, lo, hi, _ in contract(TABLE)["cmd/teleop"]
                       if f in ("vx", "vy", "wz")}
        self.subs = [session.declare_subscriber(f"robot/{robot}/ros2/status", self._status),
                     session.declare_subscriber(f"robot/{robot}/cmd/teleop", self._teleop)]

    def _status(self, s):
        try:
            data = msgpack.unpackb(s.payload.to_bytes())
            counts = {k: int(data[k]) for k in ("received", "malformed", "dropped", "errors")}
        except (ValueError, KeyError, TypeError, msgpack.UnpackException):
            return
        with self.lock:
            self.status = counts

    def _teleop(self, s):
        try:
            data = msgpack.unpackb(s.payload.to_bytes())
            usable = all(isinstance(data[k], float) and lo <= data[k] <= hi
                         for k, (lo, hi) in self.limits.items())
        except (ValueError, KeyError, TypeError, msgpack.UnpackException):
            return
        if usable:
            with self.lock:
                self.relayed += 1

    def counts(self):
        with self.lock:
            return dict(self.status) if self.status else None

    def close(self):
        for sub in self.subs:
            sub.undeclare()


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447")
    parser.add_argument("--robot", default="r0")
    parser.add_argument("--domain", type=int, default=0)
    parser.add_argument("--per-kind", type=int, default=1000)
    parser.add_argument("--rate", type=float, default=5000.0, help="samples per second at most")
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--others-drive", action="store_true",
                        help="other clients may drive the robot meanwhile: report usable "
                             "commands on cmd/teleop, but do not fail on them")
    args = parser.parse_args()
    conf = client_config(args.connect, timeout_ms=10000)
    rng, sent = random.Random(args.seed), dict.fromkeys(KINDS, 0)
    with zenoh.open(conf) as session:
        keys = cmd_vel_keys(session, args.domain)
        if len(keys) != 2:
            print(json.dumps({"survived": False, "why": f"cmd_vel subscriptions: {keys}"}))
            sys.exit(1)
        watch = Watch(session, args.robot)
        deadline = time.monotonic() + 10
        while watch.counts() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        before = watch.counts()
        tokens_before = len(list(session.liveliness().get(f"@ros2_lv/{args.domain}/**",
                                                           timeout=2.0)))
        t0 = time.monotonic()
        for i in range(args.per_kind * len(KINDS)):
            kind = KINDS[i % len(KINDS)]
            key, payload, att = sample(kind, keys, rng, i)
            session.put(key, payload, attachment=att,
                        congestion_control=zenoh.CongestionControl.BLOCK)
            sent[kind] += 1
            if args.rate and i % 100 == 0:
                time.sleep(max(0.0, t0 + i / args.rate - time.monotonic()))
        t1 = time.monotonic()
        time.sleep(2.5)  # the bridge's next status, past the last sample
        after = watch.counts()
        tokens_after = len(list(session.liveliness().get(f"@ros2_lv/{args.domain}/**",
                                                          timeout=2.0)))
        watch.close()
    total = sum(sent.values())
    delta = {k: after[k] - before[k] for k in after} if before and after else {}
    report = {"sent": total, "by_kind": sent, "fuzz_s": round(t1 - t0, 2),
              "samples_per_s": round(total / (t1 - t0)), "bridge_counts": delta,
              "relayed_to_teleop": watch.relayed, "tokens_before": tokens_before,
              "tokens_after": tokens_after}
    report["survived"] = bool(delta) and delta["errors"] == 0 and \
        (watch.relayed == 0 or args.others_drive) and \
        delta["malformed"] + delta["dropped"] >= total and tokens_after == tokens_before
    print(json.dumps(report, indent=2))
    sys.exit(0 if report["survived"] else 1)


if __name__ == "__main__":
    main()
