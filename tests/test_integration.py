"""Sim and LiDAR as real processes behind a real router, driven by a plain Zenoh client.

The client side uses only ``zenoh`` and ``msgpack`` (no project imports), as a user in
any language would.
"""

from __future__ import annotations

import logging
import struct
import threading
import time

import msgpack
import pytest
import zenoh

from tests.conftest import client_config, free_port

pytestmark = pytest.mark.integration
log = logging.getLogger(__name__)


class Watcher:
    """Collects decoded samples per key from a plain zenoh subscription."""

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.lock = threading.Lock()
        self.samples: dict[str, list[dict]] = {}
        self.sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        data = msgpack.unpackb(sample.payload.to_bytes())
        with self.lock:
            self.samples.setdefault(str(sample.key_expr), []).append(data)

    def get(self, key: str) -> list[dict]:
        with self.lock:
            return list(self.samples.get(key, []))

    def wait(self, key: str, count: int, timeout_s: float = 60.0) -> list[dict]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            got = self.get(key)
            if len(got) >= count:
                return got
            time.sleep(0.02)
        raise AssertionError(f"{key}: {len(self.get(key))} samples, wanted {count}")


def send_commands(session: zenoh.Session, key: str, vx: float, t_of, until,
                  timeout_s: float = 60.0) -> None:
    """Publish a 10 Hz velocity command stream until ``until()`` holds.

    Fails if it does not within ``timeout_s`` of wall time (generous: a loaded machine
    only takes longer).
    """
    deadline = time.monotonic() + timeout_s
    seq = 0
    while not until():
        assert time.monotonic() < deadline, f"{key}: not done after {timeout_s:.0f} s"
        payload = {"v": 1, "t": t_of(), "seq": seq, "vx": vx, "vy": 0.0, "wz": 0.0}
        session.put(key, msgpack.packb(payload))
        seq += 1
        time.sleep(0.1)


def wait_until(condition, what: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"{what}: not after {timeout_s:.0f} s"
        time.sleep(0.02)


@pytest.fixture
def stack(services):
    """Services first, router last: start order must not matter."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ("--connect", endpoint, "--world", "simple", "--seed", "4")
    sim = services("sim", *common, "--speed", "1")
    lidar = services("lidar", *common)
    time.sleep(0.5)
    router = services("router", "--listen", endpoint)
    return {"endpoint": endpoint, "sim": sim, "lidar": lidar, "router": router}


def test_plain_client_sees_scans_and_poses_and_drives_the_robot(stack) -> None:
    with zenoh.open(client_config(stack["endpoint"])) as session:
        watch = Watcher(session, "robot/r0/**")
        scans = watch.wait("robot/r0/lidar/scan", 3)
        poses = watch.wait("robot/r0/sim/pose", 10)

        scan = scans[-1]
        assert {"v", "t", "seq", "n", "points", "layers", "range_max"} <= scan.keys()
        assert len(scan["points"]) == 12 * scan["n"] and scan["n"] > 300
        pts = struct.unpack(f"<{3 * scan['n']}f", scan["points"])
        planar = [(pts[i] ** 2 + pts[i + 1] ** 2) ** 0.5 for i in range(0, len(pts), 3)]
        assert 2.3 < min(planar) < 2.7  # the nearest wall is 2.5 m from the room centre
        pose_times = {p["t"] for p in watch.get("robot/r0/sim/pose")}
        assert scan["t"] in pose_times  # each scan is stamped with the pose it was cast from
        assert [s["seq"] for s in scans] == sorted(s["seq"] for s in scans)
        assert poses[-1]["x"] == 0.0 and poses[-1]["vx"] == 0.0

        def now() -> float:
            return watch.get("robot/r0/sim/clock")[-1]["t"]

        def driving() -> bool:
            pose = watch.get("robot/r0/sim/pose")[-1]
            return pose["x"] > 0.2 and pose["vx"] > 0.4

        send_commands(session, "robot/r0/cmd/auto", 0.5, now, until=driving)
        quiet_since = now()
        # 0.5 s source timeout + 0.3 s brake, plus margin, of sim time
        wait_until(lambda: now() >= quiet_since + 1.2, "the sim clock")
        after = [p for p in watch.get("robot/r0/sim/pose")
                 if p["t"] >= quiet_since + 0.5 + 0.3]
        assert after and all(abs(p["vx"]) < 1e-3 for p in after)
        assert after[-1]["x"] - after[0]["x"] < 1e-3
        odom = watch.get("robot/r0/odom")[-1]
        assert abs(odom["x"] - after[-1]["x"]) < 0.05  # odometry follows, with drift
        watch.sub.undeclare()


def test_garbage_commands_are_dropped_and_the_sim_keeps_running(stack) -> None:
    with zenoh.open(client_config(stack["endpoint"])) as session:
        watch = Watcher(session, "robot/r0/sim/pose")
        watch.wait("robot/r0/sim/pose", 400)  # past 5 s of sim time
        bad = [b"\xff\x00garbage", msgpack.packb([1, 2]), msgpack.packb({"vx": "fast"}),
               msgpack.packb({"v": 1, "t": 0.0, "vx": float("nan"), "vy": 0.0, "wz": 0.0})]
        for _ in range(5):
            for payload in bad:
                session.put("robot/r0/cmd/auto", payload)
                session.put("robot/r0/cmd/teleop", payload)
            time.sleep(0.1)
        # well-formed but stale: stamped 5 s in the past
        now_t = watch.get("robot/r0/sim/pose")[-1]["t"]
        for _ in range(5):
            session.put("robot/r0/cmd/auto", msgpack.packb(
                {"v": 1, "t": max(0.01, now_t - 5.0), "seq": 0, "vx": 1.0, "vy": 0.0,
                 "wz": 0.0}))
            time.sleep(0.1)
        count = len(watch.get("robot/r0/sim/pose"))
        poses = watch.wait("robot/r0/sim/pose", count + 30)  # still publishing
        assert all(p["x"] == 0.0 and p["y"] == 0.0 for p in poses)
        assert stack["sim"].alive()
        watch.sub.undeclare()
    stack["sim"].terminate()
    assert "dropped 40 malformed and 5 stale commands" in stack["sim"].output()


# How fast the services stop is not these tests' (``zencomp up`` gives them 3 s): they wait
# up to a minute, and only a SIGKILL after it (exit code -9) or a failure fails them.
STOP_WAIT_S = 60.0


def test_every_service_exits_cleanly_on_sigterm(stack) -> None:
    with zenoh.open(client_config(stack["endpoint"])) as session:
        Watcher(session, "robot/r0/lidar/scan").wait("robot/r0/lidar/scan", 1)
    for name in ("lidar", "sim", "router"):
        took = stack[name].terminate(STOP_WAIT_S)
        log.info(f"{name} stopped {took:.2f} s after SIGTERM")
        assert stack[name].proc.returncode == 0, stack[name].output()


def test_services_waiting_for_a_missing_router_still_stop_on_sigterm(services) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    waiting = [services("sim", "--connect", endpoint), services("lidar", "--connect", endpoint)]
    time.sleep(3.0)  # well into their connection retries
    for svc in waiting:
        assert svc.alive()
        took = svc.terminate(STOP_WAIT_S)
        log.info(f"{svc.name} stopped {took:.2f} s after SIGTERM")
        assert svc.proc.returncode == 0, svc.output()


def test_emergency_stop_holds_the_robot_whatever_teleop_sends(stack) -> None:
    with zenoh.open(client_config(stack["endpoint"])) as session:
        watch = Watcher(session, "robot/r0/**")
        watch.wait("robot/r0/sim/clock", 1)

        def now() -> float:
            return watch.get("robot/r0/sim/clock")[-1]["t"]

        def vx() -> float:
            return watch.get("robot/r0/sim/pose")[-1]["vx"]

        stop_on = {"v": 1, "t": 0.0, "seq": 0, "engaged": 1}
        let_go = threading.Event()
        driver = threading.Thread(target=send_commands,
                                  args=(session, "robot/r0/cmd/teleop", 0.5, now, let_go.is_set,
                                        180.0))
        driver.start()
        try:
            wait_until(lambda: vx() > 0.4, "teleop driving")
            session.put("robot/r0/cmd/estop", msgpack.packb(stop_on))
            engaged_t = now()
            # teleop keeps sending through 2 s of sim time of the stop
            wait_until(lambda: now() > engaged_t + 2.0, "the sim clock")
        finally:
            let_go.set()
            driver.join()
        held = [p for p in watch.get("robot/r0/sim/pose") if p["t"] > engaged_t + 0.3]
        assert held and all(abs(p["vx"]) < 1e-3 for p in held)  # teleop kept sending
        session.put("robot/r0/cmd/estop", msgpack.packb({**stop_on, "engaged": 0}))
        send_commands(session, "robot/r0/cmd/teleop", 0.5, now, until=lambda: vx() > 0.3)
        watch.sub.undeclare()
