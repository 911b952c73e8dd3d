"""Floods every zencomp key with hostile payloads, as an outside client would: only ``zenoh``
and ``msgpack``, and the public key table (``docs/keys.md``) for the fields, types and
ranges it attacks.

While it sends, it watches the live stack: the liveliness tokens of every service, the
rates of ``sim/pose`` and ``lidar/scan`` (per second, during and after), and at the end
every service's status counters (``errors`` must stay 0). It prints a JSON report and
exits 0 when everything held.

    python bench/fuzz_bus.py --connect tcp/127.0.0.1:7447 --per-key 100000
"""

import argparse
import json
import math
import random
import re
import struct
import sys
import threading
import time
from pathlib import Path

import msgpack
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from report import client_config  # noqa: E402  (standard library only, like this script)

TABLE = Path(__file__).resolve().parent.parent / "docs" / "keys.md"
MAX_PAYLOAD_BYTES = 4 * 1024 * 1024  # the documented size limit
NOMINAL_HZ = {"sim/pose": 60.0, "lidar/scan": 10.0}
EXTREMES = [1e308, -1e308, 5e-324, -5e-324, 2**64 - 1, -2**63, 2**63, math.nan, math.inf,
            -math.inf, -0.0]
COMMANDS = ("cmd/auto", "cmd/teleop", "cmd/estop")  # valid ones would drive: never sent valid
KINDS = ("garbage", "truncated", "scalar", "missing", "swapped", "extreme", "outside",
         "counts", "int_keys", "duplicate_keys", "nested", "long_string", "timed")
RARE_KINDS = ("just_under", "just_over")  # 4 MiB payloads: one every --size-every


def contract(path):
    """{leaf: [(field, type, lo, hi, max_len)]} from the key table's rows."""
    table, leaf = {}, None
    for line in path.read_text().splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        if len(cells) != 8 or not cells[3].startswith("`"):
            continue
        if cells[0].startswith("`robot/<id>/"):
            leaf = cells[0].strip("`")[len("robot/<id>/"):]
        elif cells[0] == "(every key)":
            leaf = "*"
        field, kind, rng = cells[3].strip("`"), cells[4].split(",")[0], cells[6]
        lo = hi = max_len = None
        if (m := re.fullmatch(r"\[(\S+), (\S+)\]", rng)):
            number = int if kind == "int64" else float
            lo, hi = (number(float(v)) if "^" not in v else
                      (2**63 - 1 if v == "2^63-1" else -2**63) for v in m.groups())
        elif (m := re.match(r"≤ (\d+)", rng)):
            max_len = int(m.group(1))
        if (m := re.search(r"\\\|value\\\| ≤ (\S+)", rng)):
            hi = float(m.group(1))
        table.setdefault(leaf, []).append((field, kind, lo, hi, max_len))
    header = table.pop("*")
    return {leaf: header + fields for leaf, fields in table.items()}


def valid_value(kind, lo, hi, rng):
    if kind == "float64":
        return rng.uniform(max(lo, -10.0), min(hi, 10.0)) if lo is not None else 0.5
    if kind == "int64":
        return int(rng.uniform(max(lo, 0), min(hi, 1)))
    if kind == "str":
        return "fuzz"
    return b""  # bin and n*3 float32 arrays: empty


def valid_map(fields, rng):
    return {f: valid_value(k, lo, hi, rng) for f, k, lo, hi, _ in fields if f != "v"}


def wrong_type(kind, rng):
    choices = {"float64": ["1.0", b"\x00", [1.0], {"x": 1}, None, True],
               "int64": [1.5, "1", b"\x01", [1], None, False],
               "str": [1, 2.5, b"x", ["a"], None], "bin": [1, "x", [b"x"], None, 2.5]}
    return rng.choice(choices.get(kind, choices["bin"]))


def outside(kind, lo, hi, max_len, rng):
    if kind == "int64" and lo is not None:  # msgpack carries -2^63 .. 2^64-1
        beyond = [v for v in (hi + 1, lo - 1, hi * 10 + 1) if -2**63 <= v <= 2**64 - 1]
        return rng.choice(beyond or [2**64 - 1])
    if kind == "float64" and lo is not None:
        span = max(abs(hi - lo), 1.0)
        return rng.choice([hi + span * 1e-6 + 1e-9, lo - span * 1e-6 - 1e-9, hi * 10 + 1])
    if kind == "str" and max_len:
        return "x" * (max_len + 1)
    if "float32" in kind and hi is not None:
        return struct.pack("<3f", hi * 2, 0.0, 0.0)
    return b"\x00" * ((max_len or 1) + 1)


def crafted_map(items):
    """A msgpack map from (key, value) pairs, keys repeated or of any type as given."""
    body = b"".join(msgpack.packb(k, use_bin_type=True) + msgpack.packb(v, use_bin_type=True)
                    for k, v in items)
    n = len(items)
    return (bytes([0x80 | n]) if n < 16 else b"\xde" + struct.pack(">H", n)) + body


def payload(kind, leaf, fields, rng, now_t):
    """One hostile payload of ``kind`` for the key ``leaf``.

    On the command keys every payload is malformed: a valid one would drive the robot.
    """
    good = valid_map(fields, rng)
    if leaf in COMMANDS:
        good[fields[-1][0]] = None  # vx or engaged: unusable whatever else is done
    if kind == "garbage":
        return bytes(rng.getrandbits(8) for _ in range(rng.randint(0, 300)))
    if kind == "truncated":
        raw = msgpack.packb(good, use_bin_type=True)
        return raw[:rng.randint(0, max(len(raw) - 1, 0))]
    if kind == "scalar":
        return msgpack.packb(rng.choice([1, "pose", [1, 2, 3], None, 3.5, b"\x00"]))
    if kind == "missing":
        required = [f for f, k, *_ in fields if "optional" not in k and f != "t"]
        for f in rng.sample(required, k=min(len(required), rng.randint(1, 3))) or ["t"]:
            good.pop(f, None)
        if not required:
            good.pop("t")
        return msgpack.packb(good, use_bin_type=True)
    if kind == "swapped":
        f, k, *_ = rng.choice(fields)
        return msgpack.packb({**good, f: wrong_type(k, rng)}, use_bin_type=True)
    if kind == "extreme":
        numeric = [f for f, k, *_ in fields if k in ("float64", "int64")]
        if leaf in COMMANDS:
            numeric = [f for f in numeric if f != fields[-1][0]]
        return msgpack.packb({**good, rng.choice(numeric): rng.choice(EXTREMES)},
                             use_bin_type=True)
    if kind == "outside":
        f, k, lo, hi, max_len = rng.choice(fields)
        return msgpack.packb({**good, f: outside(k, lo, hi, max_len, rng)}, use_bin_type=True)
    if kind == "counts":
        return msgpack.packb({**good, "n": rng.choice([-1, 2**63 - 1, 3]), "width": -4,
                              "height": 0, "points": b"\x00" * 13, "alternatives": b"\x00" * 5},
                             use_bin_type=True)
    if kind == "int_keys":
        return crafted_map([(1, 2), *good.items(), (-7, "x")])
    if kind == "duplicate_keys":  # the last copy wins in msgpack-python: make it the bad one
        return crafted_map([*good.items(), ("t", -5.0), ("t", math.nan)])
    if kind == "nested":
        return b"\x81\xa1t" + b"\x91" * rng.randint(100, 5000) + b"\xc0"
    if kind == "long_string":
        text = [f for f, k, *_ in fields if k == "str"] or ["t"]
        return msgpack.packb({**good, rng.choice(text): "s" * rng.choice([300, 70_000])},
                             use_bin_type=True)
    if kind == "timed":  # well formed: stale, future or repeated times, foreign runs
        t = rng.choice([0.0, max(now_t - 30.0, 0.0), now_t + 2.0, now_t + 1e6, 1e9, now_t])
        return msgpack.packb({**good, "t": t, "seq": rng.choice([0, 1, 2**63 - 1]),
                              **({"run": rng.choice(["", "other", "x" * 64])}
                                 if any(f == "run" for f, *_ in fields) else {})},
                             use_bin_type=True)
    pad = MAX_PAYLOAD_BYTES - 64 if kind == "just_under" else MAX_PAYLOAD_BYTES + 1
    return msgpack.packb({**good, "data": b"\x00" * pad}, use_bin_type=True)[
        :MAX_PAYLOAD_BYTES if kind == "just_under" else None]


class Watch:
    """Counts the stack's own poses (its run) and scans (real point clouds) per wall second,
    keeps the newest sim time and every service's status; the fuzz on the same keys is
    told apart and not counted."""

    def __init__(self, session, robot):
        self.lock = threading.Lock()
        self.counts = {leaf: {} for leaf in NOMINAL_HZ}
        self.sim_t, self.run = 0.0, None
        self.status = {}
        self.subs = [session.declare_subscriber(f"robot/{robot}/{leaf}", self._count(leaf))
                     for leaf in NOMINAL_HZ]
        self.subs.append(session.declare_subscriber(f"robot/{robot}/*/status", self._status))
        deadline = time.monotonic() + 10
        while self.run is None and time.monotonic() < deadline:
            time.sleep(0.05)

    def _count(self, leaf):
        def on(sample):
            try:
                data = msgpack.unpackb(sample.payload.to_bytes())
                if leaf == "sim/pose":
                    self.run = self.run or data["run"]
                    real = data["run"] == self.run
                else:
                    real = data["n"] > 0 and len(data["points"]) == 12 * data["n"]
            except (ValueError, KeyError, TypeError, msgpack.UnpackException):
                return  # one of ours
            if not real:
                return
            second = int(time.monotonic())
            with self.lock:
                self.counts[leaf][second] = self.counts[leaf].get(second, 0) + 1
                if leaf == "sim/pose":
                    self.sim_t = data["t"]
        return on

    def _status(self, sample):
        try:
            data = msgpack.unpackb(sample.payload.to_bytes())
            name = data["service"]
            if name != str(sample.key_expr).split("/")[2]:
                return  # one of ours
            with self.lock:
                self.status[name] = {k: data.get(k, 0) for k in (
                    "received", "malformed", "dropped", "oversized", "errors", "foreign",
                    "restarts")}
        except (ValueError, KeyError, TypeError, msgpack.UnpackException):
            pass

    def min_fraction(self, leaf, start, end, mean=False):
        """The lowest (or mean) rate over the whole seconds in [start, end), as a share of
        nominal."""
        with self.lock:
            rates = [self.counts[leaf].get(s, 0) for s in range(int(start) + 1, int(end))]
        if not rates:
            return None
        return round((sum(rates) / len(rates) if mean else min(rates)) / NOMINAL_HZ[leaf], 3)

    def close(self):
        for sub in self.subs:
            sub.undeclare()


def alive(session, robot):
    return sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in
                  session.liveliness().get(f"zencomp/alive/{robot}/*", timeout=2.0)
                  if r.ok is not None)


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--connect", default="tcp/127.0.0.1:7447")
    parser.add_argument("--robot", default="r0")
    parser.add_argument("--per-key", type=int, default=10000)
    parser.add_argument("--heavy", default="",
                        help="comma-separated keys that get --per-key payloads; the others "
                             "get --light-share of it (default: every key gets all)")
    parser.add_argument("--light-share", type=float, default=1 / 3)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--rate", type=float, default=20000.0,
                        help="payloads per second at most, over all keys (0: no limit)")
    parser.add_argument("--size-every", type=int, default=5000,
                        help="one payload just under and one just over the 4 MiB limit per "
                             "this many, per key")
    parser.add_argument("--after-s", type=float, default=5.0,
                        help="seconds to keep watching once the flood ends")
    args = parser.parse_args()
    fields = contract(TABLE)
    status_fields = fields.pop("<service>/status")
    leaves = {**fields, **{f"{s}/status": status_fields for s in ("sim", "lidar", "coverage")}}
    conf = client_config(args.connect, timeout_ms=10000)
    rng = random.Random(args.seed)
    sent = dict.fromkeys(KINDS + RARE_KINDS, 0)
    with zenoh.open(conf) as session:
        before = alive(session, args.robot)
        watch = Watch(session, args.robot)
        pubs = {leaf: session.declare_publisher(f"robot/{args.robot}/{leaf}")
                for leaf in leaves}
        kinds = {leaf: [k for k in KINDS if not (leaf in COMMANDS and k == "timed")]
                 for leaf in leaves}
        gaps, t0 = [], time.monotonic()
        heavy = set(filter(None, args.heavy.split(",")))
        every = {leaf: 1 if not heavy or leaf in heavy else round(1 / args.light_share)
                 for leaf in pubs}  # a light key gets one payload in this many rounds
        counts = dict.fromkeys(pubs, 0)
        sent_so_far = 0
        for i in range(args.per_key):
            for leaf, pub in pubs.items():
                if i % every[leaf]:
                    continue
                counts[leaf] += 1
                sent_so_far += 1
                kind = (RARE_KINDS[(i // args.size_every) % 2]
                        if args.size_every and i % args.size_every == args.size_every - 1
                        else kinds[leaf][i % len(kinds[leaf])])
                pub.put(payload(kind, leaf, leaves[leaf], rng, watch.sim_t))
                sent[kind] += 1
            if i % 200 == 0:
                if args.rate:  # hold the pace
                    due = t0 + sent_so_far / args.rate
                    time.sleep(max(0.0, due - time.monotonic()))
                if i % 2000 == 0:
                    gaps += [s for s in before if s not in alive(session, args.robot)]
        t1 = time.monotonic()
        time.sleep(args.after_s)
        t2 = time.monotonic()
        after = alive(session, args.robot)
        time.sleep(1.5)  # one more status from every service
        for pub in pubs.values():
            pub.undeclare()
        watch.close()
    total = sum(sent.values())
    report = {"keys": len(leaves), "per_key": args.per_key, "sent": total, "by_key": counts,
              "by_kind": sent,
              "fuzz_s": round(t1 - t0, 2), "payloads_per_s": round(total / (t1 - t0)),
              "alive_before": before, "alive_after": after, "tokens_lost_during": sorted(
                  set(gaps)),
              "rate_during": {leaf: watch.min_fraction(leaf, t0, t1) for leaf in NOMINAL_HZ},
              "mean_rate_during": {leaf: watch.min_fraction(leaf, t0, t1, mean=True)
                                   for leaf in NOMINAL_HZ},
              "rate_after": {leaf: watch.min_fraction(leaf, t1, t2) for leaf in NOMINAL_HZ},
              "service_counts": watch.status}
    errors = sum(c["errors"] for c in watch.status.values())
    report["errors"] = errors
    report["survived"] = (bool(before) and before == after and not gaps and errors == 0
                          and all((report["rate_after"][k] or 0) >= 0.8 for k in NOMINAL_HZ))
    print(json.dumps(report, indent=2))
    sys.exit(0 if report["survived"] else 1)


if __name__ == "__main__":
    main()
