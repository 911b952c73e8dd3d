"""``zencomp doctor``: what is alive on the bus, how fast each key flows, what was dropped.

Listens for ``--listen-s`` seconds, then prints the services holding liveliness
tokens, each key's rate and the age of its last message, the services' status
counters (malformed, dropped, oversized, restarts) and the sim's speed and run.
Exits 1 when a required service is missing or a key flows at under half its
nominal rate (the sim's state at its tick rate, scans at the LiDAR's), so it can
gate scripts and health checks.
"""

from __future__ import annotations

import argparse
import threading
import time
from collections import defaultdict
from typing import TextIO

import zenoh

from shared import keys
from shared import messages as m
from shared.bus import open_session, options_from_args
from shared.schedule import CONTROL_PERIOD_S, TICK_HZ

SLOW_FRACTION = 0.5  # a key below half its nominal rate is reported as slow


def nominal_hz(speed: float) -> dict[str, float]:
    """The rates the default services publish at, at this sim speed."""
    sim, lidar = TICK_HZ * speed, speed / CONTROL_PERIOD_S
    return {keys.POSE.leaf: sim, keys.CLOCK.leaf: sim, keys.ODOM.leaf: sim,
            keys.SCAN.leaf: lidar}


class Listener:
    """Counts samples per key (no decoding in the callback) and keeps the newest of each."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.count: dict[str, int] = defaultdict(int)
        self.last: dict[str, tuple[float, bytes]] = {}

    def on_sample(self, sample: zenoh.Sample) -> None:
        key, now = str(sample.key_expr), time.monotonic()
        with self.lock:
            self.count[key] += 1
            self.last[key] = (now, sample.payload.to_bytes())


def _decode(topic: keys.Topic | None, payload: bytes) -> m.Message | None:
    if topic is None:
        return None
    try:
        return topic.message.from_bytes(payload)
    except m.MessageError:
        return None


def diagnose(args: argparse.Namespace, out: TextIO) -> int:
    robot, listen = args.robot, Listener()
    with open_session(options_from_args(args)) as session:
        sub = session.declare_subscriber(keys.robot_key(robot, "**"), listen.on_sample)
        t0 = time.monotonic()
        time.sleep(args.listen_s)
        alive = sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in
                       session.liveliness().get(keys.alive_key(robot, "*"), timeout=2.0)
                       if r.ok is not None)
        given_up = sorted(str(r.ok.key_expr).rsplit("/", 1)[-1] for r in
                          session.liveliness().get(keys.given_up_key(robot, "*"), timeout=2.0)
                          if r.ok is not None)
        sub.undeclare()
        span, now = time.monotonic() - t0, time.monotonic()
    problems = [f"required service {s!r} is not on the bus" for s in args.require if
                s not in alive]
    problems += [f"zencomp up gave up on {s!r} after too many crashes (the rest runs on)"
                 for s in given_up]
    with listen.lock:
        counts, last = dict(listen.count), dict(listen.last)
    clock = _decode(keys.CLOCK, last.get(keys.CLOCK.key(robot), (0, b""))[1])
    speed = clock.speed if clock is not None else 1.0
    out.write(f"robot {robot}: services alive: {', '.join(alive) or 'none'}\n")
    if clock is not None:
        out.write(f"sim: t={clock.t:.1f} s, speed {clock.speed:g}, run {clock.run or '-'}\n")
    out.write(f"{'key':<34} {'Hz':>8} {'nominal':>8} {'last (s ago)':>12}\n")
    nominal = nominal_hz(speed) if speed > 0 else {}
    for key in sorted(counts):
        leaf = "/".join(key.split("/")[2:])
        rate, want = counts[key] / span, nominal.get(leaf)
        flag = ""
        if want and rate < SLOW_FRACTION * want:
            flag = "  SLOW"
            problems.append(f"{leaf} flows at {rate:.1f} Hz, nominal {want:g} Hz")
        out.write(f"{leaf:<34} {rate:8.1f} {want or 0:8.1f} {now - last[key][0]:12.2f}{flag}\n")
    statuses = [s for key, (_, p) in sorted(last.items()) if key.endswith("/status")
                if (s := _decode(keys.topic_for_key(key), p)) is not None]
    if statuses:
        out.write(f"{'service':<12} {'busy %':>7} {'in':>8} {'out':>8} {'malformed':>9} "
                  f"{'dropped':>8} {'oversized':>9} {'restarts':>8}\n")
    for s in statuses:
        out.write(f"{s.service:<12} {s.busy_pct:7.1f} {s.received:8d} {s.published:8d} "
                  f"{s.malformed:9d} {s.dropped:8d} {s.oversized:9d} {s.restarts:8d}\n")
    for problem in problems:
        out.write(f"PROBLEM: {problem}\n")
    out.write("ok\n" if not problems else f"{len(problems)} problem(s)\n")
    return 1 if problems else 0
