"""Recovery: the router restarted under ``zencomp up``, and a command publisher that dies."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time

import msgpack
import pytest
import zenoh

from tests.conftest import ROOT, client_config, free_port

pytestmark = pytest.mark.integration

# a teleop client in its own process: holds the teleop token, drives forward at 10 Hz
DRIVER = textwrap.dedent('''
    import json, sys, time
    import msgpack, zenoh
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([sys.argv[1]]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "-1")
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


class Stack:
    """A bare robot under ``zencomp up`` and a recorder of its poses (wall-time stamped)."""

    def __init__(self) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.up = subprocess.Popen(
            [sys.executable, "-m", "services", "up", "--world", "box1", "--behaviour", "none",
             "--no-viewer", "--zenoh-listen", self.endpoint], cwd=ROOT,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=lambda: self.lines.extend(self.up.stdout), daemon=True).start()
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

    def wait_moving(self, timeout_s: float = 30) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if self.poses and self.poses[-1][1]["vx"] > 0.25:
                    return
            time.sleep(0.05)
        raise TimeoutError("the robot never drove")

    def pid(self, name: str) -> int:
        found = [int(m[1]) for line in self.lines if (m := re.search(
            rf"(?:started|restarted) {name}\s+pid (\d+)", line))]
        return found[-1]

    def close(self) -> None:
        self.sub.undeclare()
        self.session.close()
        os.killpg(self.up.pid, signal.SIGTERM)
        self.up.wait(timeout=20)


def driver(endpoint: str, vx: float) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-I", "-c", DRIVER, endpoint, str(vx)], cwd="/")


def test_a_dead_command_publisher_brakes_the_robot_at_once_not_at_the_timeout() -> None:
    stack = Stack()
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
        assert slowing < 0.25, f"the brake began {slowing:.2f} s after the publisher died"
        assert abs(after[-1][1]["vx"]) < 0.02
    finally:
        drive.kill()
        stack.close()


def test_the_router_restarted_by_up_brings_traffic_back_and_the_robot_stopped() -> None:
    stack = Stack()
    drive = driver(stack.endpoint, 0.3)
    try:
        stack.wait_moving()
        time.sleep(0.5)
        os.kill(stack.pid("router"), signal.SIGKILL)
        killed = time.monotonic()
        before = stack.poses[-1][1]
        drive.kill()  # the operator lets go while the bus is down
        deadline = killed + 15
        while time.monotonic() < deadline and not stack.since(killed + 0.5):
            time.sleep(0.05)
        back = stack.since(killed + 0.5)
        assert back, "no pose after the router's restart"
        assert back[0][0] - killed < 5.0, f"traffic back after {back[0][0] - killed:.1f} s"
        first = back[0][1]
        moved = math.dist((before["x"], before["y"]), (first["x"], first["y"]))
        assert moved < 0.35, f"the robot went on {moved:.2f} m without commands"
        assert abs(first["vx"]) < 0.02
        assert any("restarted router" in line for line in stack.lines)
    finally:
        drive.kill()
        stack.close()
