"""``zencomp up`` restarts crashed services with backoff, and gives up past its limit."""

from __future__ import annotations

import io
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from services.up.launcher import Launcher, UpConfig
from services.up.supervisor import RestartPolicy, Restarts
from shared.bus import ZenohOptions, open_session
from shared.config import ConfigError
from tests.conftest import ROOT, client_config, free_port


def test_backoff_doubles_to_its_cap_and_the_limit_holds_per_minute() -> None:
    r = Restarts(RestartPolicy(max_per_minute=6))
    assert [r.delay_after_crash_s(float(k), -9) for k in range(6)] == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0]
    assert r.delay_after_crash_s(6.0, -9) is None            # a seventh crash within the minute
    assert r.delay_after_crash_s(63.0, 1) == 4.0  # those at 0-2 s left the minute; 3-5 s are in it
    fresh = Restarts(RestartPolicy())
    assert fresh.delay_after_crash_s(0.0, 2) is None         # a usage error would fail again
    assert Restarts(RestartPolicy(mode="no")).delay_after_crash_s(0.0, -9) is None
    with pytest.raises(ConfigError, match="on-failure or no"):
        RestartPolicy(mode="always")


BARE = ("--world", "box1", "--behaviour", "none", "--no-viewer")


@pytest.mark.integration
def test_a_killed_service_is_restarted_and_its_data_resumes_within_3_s(zencomp_up) -> None:
    up = zencomp_up(*BARE)
    scans: list[float] = []
    with zenoh.open(client_config(up.endpoint)) as session:
        sub = session.declare_subscriber("robot/r0/lidar/scan",
                                         lambda s: scans.append(time.monotonic()))
        deadline = time.monotonic() + 30
        while not scans and time.monotonic() < deadline:
            time.sleep(0.05)
        assert scans, "no scans before the kill"
        os.kill(up.pid("lidar"), signal.SIGKILL)
        killed = time.monotonic()
        time.sleep(0.3)
        while time.monotonic() < killed + 10 and not any(t > killed + 0.3 for t in scans):
            time.sleep(0.05)
        sub.undeclare()
    resumed = [t for t in scans if t > killed + 0.3]
    assert resumed and resumed[0] - killed < 3.0, "scans did not resume within 3 s"
    out = up.output()
    assert "lidar crashed with code -9; its last lines:" in out
    assert re.search(r"restarted lidar pid \d+ \(1 in the last minute\)", out)
    assert up.proc.poll() is None  # the rest kept running


def wait_alive(up, *names: str) -> None:
    """Until each of ``names`` holds its liveliness token on ``up``'s router (it is up)."""
    with zenoh.open(client_config(up.endpoint)) as session:
        deadline = time.monotonic() + 60
        while not set(names) <= {str(r.ok.key_expr).rsplit("/", 1)[1] for r in
                                 session.liveliness().get("zencomp/alive/r0/*", timeout=1.0)
                                 if r.ok}:
            assert time.monotonic() < deadline, up.output()
            time.sleep(0.05)


def kill_twice(up, name: str) -> None:
    """Kill ``name`` once it is up, then its restart once that is up: past a restart
    limit of 1."""
    first = up.pid(name)
    wait_alive(up, name)
    os.kill(first, signal.SIGKILL)
    second = up.pid(name, after=len(up.lines))
    assert second != first
    wait_alive(up, name)
    os.kill(second, signal.SIGKILL)


@pytest.mark.integration
def test_past_its_restart_limit_a_watching_service_is_given_up_alone(zencomp_up) -> None:
    up = zencomp_up(*BARE, "--restart-limit", "1")
    kill_twice(up, "lidar")
    deadline = time.monotonic() + 30
    while "giving up on lidar" not in up.output():
        assert time.monotonic() < deadline and up.proc.poll() is None, up.output()
        time.sleep(0.1)
    assert "giving up on lidar alone (1 restarts in the last minute); everything else keeps " \
        "running" in up.output()
    poses: list[float] = []
    with zenoh.open(client_config(up.endpoint)) as session:
        sub = session.declare_subscriber("robot/r0/sim/pose", lambda s: poses.append(1.0))
        deadline = time.monotonic() + 10
        while len(poses) <= 50:  # 120 Hz nominal
            assert time.monotonic() < deadline, f"the sim stopped with the lidar: {len(poses)}"
            time.sleep(0.05)
        sub.undeclare()
    doctor = subprocess.run([sys.executable, "-m", "services", "doctor", "--connect",
                             up.endpoint, "--listen-s", "1.5"], cwd=ROOT, capture_output=True,
                            text=True, timeout=60)
    assert doctor.returncode == 1
    assert "zencomp up gave up on 'lidar' after too many crashes" in doctor.stdout
    assert up.proc.poll() is None


@pytest.mark.integration
def test_past_its_restart_limit_the_simulator_stops_the_run(zencomp_up) -> None:
    up = zencomp_up(*BARE, "--restart-limit", "1")
    kill_twice(up, "sim")
    code = up.wait(30)
    out = up.output()
    assert code != 0
    assert "giving up on sim (1 restarts in the last minute); the robot needs it, so the run " \
        "stops" in out
    assert "all services stopped" in out


class Stand:
    """A child of ``zencomp up`` under a service's name, running ``code`` instead."""

    def __init__(self, name: str, code: str) -> None:
        self.name, self.code = name, code

    def command(self) -> list[str]:
        return [sys.executable, "-c", self.code]


CRASH, IDLE = "import sys; sys.exit(1)", "import time; time.sleep(60)"
FAST = RestartPolicy(backoff_min_s=0.05, backoff_max_s=0.08, max_per_minute=2)


def crash_under_up(name: str, endpoint: str):
    """``zencomp up``'s launcher over stand-ins for router, sim, LiDAR and viewer, where
    ``name`` exits 1 each time it starts: the launcher, its log, its waiting thread and
    the code ``wait`` returned (a list, empty while it waits)."""
    out = io.StringIO()
    launcher = Launcher(UpConfig(behaviour=None, viewer=False, listen=endpoint,
                                 restart=FAST, open_bus=True), out)  # on the test's own bus
    launcher.specs = {n: Stand(n, CRASH if n == name else IDLE)
                      for n in ("router", "sim", "lidar", "viewer")}
    launcher.restarts = {n: Restarts(FAST) for n in launcher.specs}
    stop, ended = threading.Event(), []
    launcher.start()
    waiter = threading.Thread(target=lambda: ended.append(launcher.wait(stop)))
    waiter.start()
    deadline = time.monotonic() + 20
    while waiter.is_alive() and f"giving up on {name}" not in out.getvalue():
        assert time.monotonic() < deadline, out.getvalue()
        time.sleep(0.02)
    return launcher, out, waiter, stop, ended


@pytest.mark.parametrize("name, stops", [("router", True), ("sim", True), ("lidar", False)])
def test_past_its_limit_router_or_sim_stops_the_run_and_any_other_is_given_up_alone(
        name, stops) -> None:
    """docs/reliability.md's table, acted out: 0.05 s then 0.08 s (capped) before the two
    restarts a minute allows, then the run stops (router, sim) or goes on without it."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    listen = ZenohOptions(mode="peer", connect=(), listen=(endpoint,))
    with open_session(listen) as session:
        launcher, out, waiter, stop, ended = crash_under_up(name, endpoint)
        try:
            if stops:
                waiter.join(timeout=20)
                assert ended == [1], out.getvalue()
            else:  # given up: its token is on the bus, the rest runs and wait goes on
                deadline = time.monotonic() + 20
                while not (tokens := [str(r.ok.key_expr) for r in session.liveliness().get(
                        "zencomp/given-up/r0/*", timeout=1.0) if r.ok]):
                    assert time.monotonic() < deadline, out.getvalue()
                assert tokens == [f"zencomp/given-up/r0/{name}"]
                assert waiter.is_alive() and ended == []
                assert all(p.poll() is None for n, p in launcher.children.items() if n != name)
        finally:
            stop.set()
            waiter.join(timeout=20)
            launcher.stop()
    log = out.getvalue()
    said = [re.sub(r"pid \d+", "pid N", line.split("| ", 1)[1]) for line in log.splitlines()
            if line.startswith("zencomp   | restart")]
    assert said == [f"restarting {name} in 0.05 s",
                    f"restarted {name} pid N (1 in the last minute)",
                    f"restarting {name} in 0.08 s",
                    f"restarted {name} pid N (2 in the last minute)"]
    reason = ("the robot needs it, so the run stops" if stops else
              "everything else keeps running (see zencomp doctor)")
    alone = "" if stops else " alone"
    assert f"giving up on {name}{alone} (2 restarts in the last minute); {reason}" in log
    assert ended == ([1] if stops else [0]) and "all services stopped" in log
    assert all(p.poll() is not None for p in launcher.children.values())
    page = (ROOT / "docs" / "reliability.md").read_text()
    assert "| router, sim | the run stops" in page


def gone(pid: int) -> bool:
    """No such process, or only its zombie (reaped by whoever inherited it)."""
    try:
        state = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True
    return "State:\tZ" in state


@pytest.mark.integration
def test_no_service_outlives_a_killed_launcher(zencomp_up) -> None:
    up = zencomp_up(*BARE)
    pids = {name: up.pid(name) for name in ("router", "sim", "lidar")}
    wait_alive(up, "sim", "lidar")  # through the router: all three are up
    os.kill(up.proc.pid, signal.SIGKILL)  # no chance to stop its children
    deadline = time.monotonic() + 15
    while not all(gone(pid) for pid in pids.values()):
        assert time.monotonic() < deadline, {n: p for n, p in pids.items() if not gone(p)}
        time.sleep(0.1)


def test_the_default_policy_is_the_documented_one() -> None:
    """docs/reliability.md: on-failure, backoff doubling from 0.5 s to 8 s, 5 restarts a minute."""
    from services.cli.main import parser
    args = parser().parse_args(["up"])
    assert (args.restart, args.restart_limit) == ("on-failure", 5)
    r = Restarts(RestartPolicy(max_per_minute=args.restart_limit))
    assert [r.delay_after_crash_s(float(k), 1) for k in range(5)] == [0.5, 1.0, 2.0, 4.0, 8.0]
    assert r.delay_after_crash_s(5.0, 1) is None  # the sixth crash within the minute: given up
