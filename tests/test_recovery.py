"""Recovery: the router restarted under ``zencomp up``, and a command publisher that dies."""

from __future__ import annotations

import logging
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import msgpack
import pytest
import zenoh

from tests.conftest import Up, client_config

pytestmark = pytest.mark.integration
log = logging.getLogger(__name__)

# a teleop client in its own process: holds the teleop token, drives forward at 10 Hz
DRIVER = textwrap.dedent('''
    import json, sys, time
    import msgpack, zenoh
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "30000")
    with zenoh.open(conf) as s:
        token = s.liveliness().declare_token("zencomp/alive/r0/teleop")
        pub = s.declare_publisher("robot/r0/cmd/teleop")
        seq = 0
        while True:
            pub.put(msgpack.packb({"v": 1, "t": 0.0, "seq": seq, "vx": float(sys.argv[2]),
                                   "vy": 0.0, "wz": 0.0}))
            seq += 1
            time.sleep(0.1)
''')


BARE = ("--world", "box1", "--behaviour", "none", "--no-viewer")


class Stack:
    """A bare robot under ``zencomp up`` and a recorder of its poses (wall-time stamped)."""

    def __init__(self, up: Up) -> None:
        self.up = up
        self.endpoint = self.up.endpoint
        self.lines = self.up.lines
        self.poses: list[tuple[float, dict]] = []
        self.lock = threading.Lock()
        self.session = zenoh.open(client_config(self.endpoint))
        self.sub = self.session.declare_subscriber("robot/r0/sim/pose", self._keep)

    def _keep(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.poses.append((time.monotonic(), msgpack.unpackb(sample.payload.to_bytes())))

    def since(self, t: float) -> list[tuple[float, dict]]:
        with self.lock:
            return [p for p in self.poses if p[0] > t]

    def wait_moving(self, timeout_s: float = 60) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if self.poses and self.poses[-1][1]["vx"] > 0.25:
                    return
            time.sleep(0.05)
        raise TimeoutError("the robot never drove")

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()


def driver(endpoint: str, vx: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-I", "-c", DRIVER, endpoint, str(vx)], cwd="/")


def test_a_dead_command_publisher_brakes_the_robot_at_once_not_at_the_timeout(zencomp_up) -> None:
    stack = Stack(zencomp_up(*BARE))
    drive = driver(stack.endpoint, 0.5)
    try:
        stack.wait_moving()
        time.sleep(0.5)
        drive.kill()  # its token vanishes with its connection
        killed = time.monotonic()
        time.sleep(1.5)
        after = stack.since(killed)
        slowing = next(t for t, p in after if p["vx"] < 0.45) - killed
        # the teleop timeout is 0.5 s: braking that starts well before it came from liveliness
        # (measured: 14-17 ms from the kill to the first slower pose)
        assert slowing < 0.15, f"the brake began {slowing:.2f} s after the publisher died"
        assert abs(after[-1][1]["vx"]) < 0.02
    finally:
        drive.kill()
        stack.close()


def test_the_router_restarted_by_up_brings_traffic_back_and_the_robot_stopped(
        zencomp_up) -> None:
    stack = Stack(zencomp_up(*BARE))
    drive = driver(stack.endpoint, 0.3)
    try:
        stack.wait_moving()
        time.sleep(0.5)
        os.kill(stack.up.pid("router"), signal.SIGKILL)
        killed = time.monotonic()
        before = stack.poses[-1][1]
        drive.kill()  # the operator lets go while the bus is down
        # how long it takes is bench/recovery.py's (median 0.97 s, at most 1.71 s); here the
        # deadline is only so generous that a loaded machine slows the test without failing it
        deadline = killed + 60
        while time.monotonic() < deadline and not stack.since(killed + 0.5):
            time.sleep(0.05)
        back = stack.since(killed + 0.5)
        assert back, "no pose within 60 s of the router's kill: traffic never came back"
        log.info(f"traffic back {back[0][0] - killed:.2f} s after the router's kill")
        first = back[0][1]
        moved = math.dist((before["x"], before["y"]), (first["x"], first["y"]))
        assert moved < 0.35, f"the robot went on {moved:.2f} m without commands"
        assert abs(first["vx"]) < 0.02
        assert any("restarted router" in line for line in stack.lines)
    finally:
        drive.kill()
        stack.close()


def moving(pose: dict) -> bool:
    return math.hypot(pose["vx"], pose["vy"]) > 0.1 or abs(pose["wz"]) > 0.3


def standing(pose: dict) -> bool:
    return math.hypot(pose["vx"], pose["vy"]) < 0.02 and abs(pose["wz"]) < 0.05


SWEEP = ("--world", "simple", "--no-viewer", "--preset", "final")


def wait_moving_fast(stack: Stack, timeout_s: float = 60) -> None:
    """Until the sweep drives at 0.3 m/s or more (so there is something to brake)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with stack.lock:
            if stack.poses and math.hypot(stack.poses[-1][1]["vx"],
                                          stack.poses[-1][1]["vy"]) > 0.3:
                return
        time.sleep(0.01)
    raise TimeoutError("the sweep never drove")


def test_a_killed_controller_brakes_the_robot_from_its_token_within_0_35_s(zencomp_up) -> None:
    """Its liveliness token vanishes with it: braking from top speed takes 0.19 s, so the
    robot stands well before the 0.25 s timeout plus that brake (0.44 s) would have it."""
    stack = Stack(zencomp_up(*SWEEP))
    try:
        wait_moving_fast(stack)
        os.kill(stack.up.pid("controller"), signal.SIGKILL)
        killed = time.monotonic()
        time.sleep(1.0)
        after = stack.since(killed)
        assert after and moving(after[0][1]), "the robot was not moving at the kill"
        stood = next(t for t, p in after if standing(p)) - killed
        assert stood < 0.35, f"standing {stood:.3f} s after the kill"
    finally:
        stack.close()


def test_a_frozen_controller_stops_the_robot_at_the_auto_timeout_plus_the_brake(
        zencomp_up) -> None:
    """SIGSTOP keeps its token alive, so only the 0.25 s timeout can stop the base: standing
    within 0.25 s + 0.19 s (braking from top speed) + 0.1 s (the bus and a tick) of the last
    command, and not before the timeout."""
    stack = Stack(zencomp_up(*SWEEP))
    commands: list[float] = []
    sub = stack.session.declare_subscriber("robot/r0/cmd/auto",
                                           lambda s: commands.append(time.monotonic()))
    pid = None
    try:
        wait_moving_fast(stack)
        deadline = time.monotonic() + 10
        while len(commands) < 3:  # the subscriber hears the controller
            assert time.monotonic() < deadline, "no cmd/auto reached the test's subscriber"
            time.sleep(0.01)
        pid = stack.up.pid("controller")
        os.kill(pid, signal.SIGSTOP)
        frozen = time.monotonic()
        time.sleep(1.5)
        before = [t for t in commands if t <= frozen + 0.05]
        assert before and len(before) == len(commands), "commands went on after SIGSTOP"
        last = before[-1]
        after = stack.since(last)
        stood = next(t for t, p in after if standing(p)) - last
        still_moving = [t - last for t, p in after if moving(p)]
        assert stood <= 0.25 + 0.19 + 0.1, f"standing {stood:.3f} s after the last command"
        assert still_moving and max(still_moving) >= 0.2, "it stopped before the timeout"
    finally:
        sub.undeclare()
        if pid is not None:
            os.kill(pid, signal.SIGCONT)
        stack.close()
