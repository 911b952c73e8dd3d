"""``zencomp doctor``: what is alive on the bus, how fast each key flows, what was dropped.

Listens for ``--listen-s`` seconds, then prints the services holding liveliness
tokens, each key's rate and the age of its last message, the services' status
counters (malformed, dropped, oversized, restarts) and the sim's speed and run.
Exits 1 when a required service is missing, a service was given up, or a key
flows at under half its nominal rate (every key with one: the sim's state at its
tick rate, scans, commands, controller states and localiser output at the
control rate, images at the camera's, coverage stats once a sim second, every
status once a wall second; a live service's keys count as expected even when
none arrived), so it can gate scripts and health checks. Event keys (contacts,
teleop, emergency stops, markers, sync trials) are listed as not rate-checked.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
import time
from collections import defaultdict
from typing import TextIO

import zenoh

from shared import keys
from shared import messages as m
from shared.bus import SessionAbortedError, add_zenoh_args, open_session, options_from_args
from shared.bus.service import STATUS_PERIOD_S
from shared.keys import DEFAULT_ROBOT_ID
from shared.schedule import CONTROL_PERIOD_S, TICK_HZ
from shared.terminal import shown

SLOW_FRACTION = 0.5  # a key below half its nominal rate is reported as slow
CAMERA_HZ = 5.0      # the camera's default images per sim second
STATS_HZ = 1.0       # coverage/stats per sim second
# keys that are sent on events, not at a rate: never rate-checked, and why
EVENT_KEYS = {keys.CONTACT.leaf: "sent when a contact begins",
              keys.CMD_TELEOP.leaf: "sent while someone drives",
              keys.CMD_ESTOP.leaf: "sent on a latch or a release",
              keys.CONTROLLER_MARKERS.leaf: "sent when the controller has something to show",
              keys.SYNC_TRIAL.leaf: "sent when a synchronous trial begins"}
# what each live service must keep publishing (besides its status)
PUBLISHES = {"sim": (keys.CLOCK, keys.POSE, keys.ODOM), "lidar": (keys.SCAN,),
             "controller": (keys.CMD_AUTO, keys.CONTROLLER_STATE),
             "coverage": (keys.COVERAGE_STATS,), "camera": (keys.CAMERA_IMAGE,),
             "localiser": (keys.LOCALISER_POSE, keys.LOCALISER_FEATURES)}
NO_STATUS = keys.NO_STATUS_SERVICES


def nominal_hz(speed: float) -> dict[str, float]:
    """The rates the default services publish at, at this sim speed (0: as fast as
    possible, so only the wall-clock status keys have one)."""
    per_tick, per_period = TICK_HZ * speed, speed / CONTROL_PERIOD_S
    rates = {keys.POSE.leaf: per_tick, keys.CLOCK.leaf: per_tick, keys.ODOM.leaf: per_tick,
             keys.SCAN.leaf: per_period, keys.CMD_AUTO.leaf: per_period,
             keys.CONTROLLER_STATE.leaf: per_period, keys.LOCALISER_POSE.leaf: per_period,
             keys.LOCALISER_FEATURES.leaf: per_period, keys.CAMERA_IMAGE.leaf: CAMERA_HZ * speed,
             keys.COVERAGE_STATS.leaf: STATS_HZ * speed}
    return {leaf: hz for leaf, hz in rates.items() if hz > 0}


def status_hz(leaf: str) -> float | None:
    """Every ``<service>/status`` comes once a wall second, whatever the sim's speed."""
    return 1.0 / STATUS_PERIOD_S if leaf.endswith(f"/{keys.STATUS_LEAF}") else None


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
    problems = [f"required service {shown(s)!r} is not on the bus" for s in args.require if
                s not in alive]
    problems += [f"zencomp up gave up on {shown(s)!r} after too many crashes (the rest runs "
                 "on)" for s in given_up]
    speakers = {key.split("/")[2] for key in listen.count if key.endswith("/status")}
    problems += [f"{shown(s)}/status arrives, but no {shown(s)!r} holds a liveliness token: "
                 "a client that is not the service speaks for it, or the service lost its "
                 "session" for s in sorted(speakers - set(alive))]
    with listen.lock:
        counts, last = dict(listen.count), dict(listen.last)
    clock = _decode(keys.CLOCK, last.get(keys.CLOCK.key(robot), (0, b""))[1])
    speed = clock.speed if clock is not None else 1.0
    out.write(f"robot {shown(robot)}: services alive: {shown(', '.join(alive)) or 'none'}\n")
    if clock is not None:
        out.write(f"sim: t={clock.t:.1f} s, speed {clock.speed:g}, run "
                  f"{shown(clock.run) or '-'}\n")
    out.write(f"{'key':<34} {'Hz':>8} {'nominal':>8} {'last (s ago)':>12}\n")
    nominal = nominal_hz(speed)
    expected = {keys.robot_key(robot, t.leaf) for s in alive for t in PUBLISHES.get(s, ())}
    expected |= {keys.status_topic(s).key(robot) for s in alive if s not in NO_STATUS}
    unchecked: dict[str, str] = {}
    for key in sorted(set(counts) | expected):
        leaf = shown("/".join(key.split("/")[2:]))
        rate, want = counts.get(key, 0) / span, nominal.get(leaf) or status_hz(leaf)
        flag = ""
        if want and rate < SLOW_FRACTION * want:
            flag = "  SLOW" if key in counts else "  MISSING"
            problems.append(f"{leaf} flows at {rate:.1f} Hz, nominal {want:g} Hz")
        elif not want:
            unchecked[leaf] = EVENT_KEYS.get(leaf, "no nominal rate at this speed"
                                             if speed == 0 else "not a key of the table")
        age = f"{now - last[key][0]:12.2f}" if key in last else f"{'never':>12}"
        out.write(f"{leaf:<34} {rate:8.1f} {want or 0:8.1f} {age}{flag}\n")
    if unchecked:
        out.write("not rate-checked: " + "; ".join(f"{leaf} ({why})"
                                                   for leaf, why in unchecked.items()) + "\n")
    statuses = [s for key, (_, p) in sorted(last.items()) if key.endswith("/status")
                if (s := _decode(keys.topic_for_key(key), p)) is not None]
    if statuses:
        out.write(f"{'service':<12} {'busy %':>7} {'in':>8} {'out':>8} {'malformed':>9} "
                  f"{'dropped':>8} {'oversized':>9} {'restarts':>8}\n")
    for s in statuses:
        out.write(f"{shown(s.service):<12} {s.busy_pct:7.1f} {s.received:8d} {s.published:8d} "
                  f"{s.malformed:9d} {s.dropped:8d} {s.oversized:9d} {s.restarts:8d}\n")
    for problem in problems:
        out.write(f"PROBLEM: {problem}\n")
    unrated = [leaf for leaf in unchecked if leaf not in EVENT_KEYS]
    if problems:
        out.write(f"{len(problems)} problem(s)\n")
    elif unrated or clock is None:  # never "ok" while a rate could not be checked
        out.write("no problem found, but not checked: " + (
            "the sim's speed (no clock arrived); " if clock is None else "") +
            (f"the rates of {', '.join(unrated)}" if unrated else "the rates at its speed")
            + "\n")
    else:
        out.write("ok\n")
    return 1 if problems else 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    doctor = sub.add_parser("doctor", help="what is alive, how fast each key flows, drops; "
                            "exit 1 on a missing service or a slow key")
    doctor.add_argument("--robot", default=os.environ.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID))
    doctor.add_argument("--listen-s", type=float, default=3.0, help="how long to listen")
    doctor.add_argument("--require", type=lambda v: [x for x in v.split(",") if x],
                        default=["sim"], help="services that must be alive (comma-separated)")
    add_zenoh_args(doctor)
    doctor.set_defaults(run=run_command)


def run_command(args: argparse.Namespace) -> int:
    logging.basicConfig(level=logging.WARNING, format="zencomp: %(message)s", stream=sys.stderr)
    try:
        return diagnose(args, sys.stdout)
    except SessionAbortedError:
        return 1
