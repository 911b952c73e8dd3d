"""Health you can ask for: 1 Hz status per service, ``zencomp doctor``, waiting said aloud."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time

import msgpack
import pytest
import zenoh

from shared import keys
from shared import messages as m
from tests.conftest import ROOT, client_config, free_port

pytestmark = pytest.mark.integration


def until(condition, what, timeout_s: float = 60.0) -> None:
    """Until ``condition()`` holds; ``what()`` says what was missing if it never does."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, what()
        time.sleep(0.05)


def doctor(router: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "services", "doctor", "--connect", router,
                           "--listen-s", "2.5", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


def health(router: str, service: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "services", "health", "--connect", router,
                           "--service", service], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)


def test_services_report_status_and_doctor_finds_what_is_missing(services, router) -> None:
    common = ("--connect", router, "--world", "box1")
    services("sim", *common)
    services("lidar", *common)
    statuses: dict[str, list[m.ServiceStatus]] = {}
    with zenoh.open(client_config(router)) as session:
        sub = session.declare_subscriber("robot/r0/*/status", lambda s: statuses.setdefault(
            str(s.key_expr).split("/")[2], []).append(
                m.ServiceStatus.from_bytes(s.payload.to_bytes())))
        until(lambda: {"sim", "lidar"} <= set(statuses) and json.loads(
            statuses["lidar"][-1].inputs).get("sim/pose", 0) > 10, lambda: statuses)
        pub = session.declare_publisher(keys.CMD_AUTO.key("r0"))
        until(lambda: pub.matching_status.matching, lambda: "the sim never subscribed")
        for _ in range(5):
            pub.put(b"\xc1 not msgpack")
        pub.put(msgpack.packb({"v": 1, "t": 0.0, "vx": "fast"}))
        until(lambda: statuses["sim"][-1].malformed >= 6 and statuses["sim"][-1].published
              > 100 and len(statuses["lidar"]) >= 2,
              lambda: (statuses["sim"][-1], len(statuses["lidar"])), timeout_s=20)
        sub.undeclare()
    sim = statuses["sim"][-1]
    assert sim.malformed == 6 and sim.received >= 6 and sim.published > 100
    first, lidar = statuses["lidar"][0], statuses["lidar"][-1]
    assert json.loads(lidar.inputs)["sim/pose"] > 10 and lidar.published > 10
    assert lidar.published > first.published  # each status counts on from the last

    ok = doctor(router, "--require", "sim,lidar")
    assert ok.returncode == 0, ok.stdout + ok.stderr
    assert "services alive: lidar, sim" in ok.stdout and "run " in ok.stdout
    rows = {line.split()[0]: line.split()[1:] for line in ok.stdout.splitlines()
            if line.startswith(("sim/", "lidar/"))}
    assert rows["sim/pose"][1] == "60.0" and rows["lidar/scan"][1] == "10.0"
    assert rows["sim/status"][1] == rows["lidar/status"][1] == "1.0"  # status is rate-checked
    missing = doctor(router, "--require", "sim,lidar,controller")
    assert missing.returncode == 1
    assert "required service 'controller' is not on the bus" in missing.stdout

    # a token alone is no health, and a status with no token is someone else speaking
    with zenoh.open(client_config(router)) as session:
        fake = session.liveliness().declare_token("zencomp/alive/r0/camera")
        ghost = m.ServiceStatus(t=0.0, service="ghost", uptime_s=1.0, busy_pct=0.0,
                                received=0, published=0, malformed=0, dropped=0, oversized=0,
                                restarts=0, errors=0, inputs="{}")
        stop = threading.Event()
        speaker = threading.Thread(target=lambda: [
            session.put(keys.status_topic("ghost").key("r0"), ghost.to_bytes())
            for _ in iter(lambda: stop.wait(0.3), True)])
        speaker.start()
        try:
            camera = health(router, "camera")
            lidar_ok = health(router, "lidar")
            told = doctor(router, "--require", "sim,lidar")
        finally:
            stop.set()
            speaker.join()
            fake.undeclare()
    assert camera.returncode == 1 and "camera holds a token but sent no status" in camera.stderr
    assert lidar_ok.returncode == 0, lidar_ok.stderr
    assert told.returncode == 1
    assert "PROBLEM: ghost/status arrives, but no 'ghost' holds a liveliness token" in told.stdout
    assert "PROBLEM: camera/status flows at 0.0 Hz" in told.stdout


@pytest.mark.integration
def test_doctor_catches_a_live_service_whose_keys_stop_and_names_event_keys(services,
                                                                         router) -> None:
    common = ("--connect", router, "--world", "box1")
    services("sim", *common)
    lidar = services("lidar", *common)
    with zenoh.open(client_config(router)) as session:
        scans: list[int] = []
        sub = session.declare_subscriber(keys.SCAN.key("r0"), lambda s: scans.append(1))
        until(lambda: len(scans) >= 3, lambda: "the lidar never scanned")  # both are up
        sub.undeclare()
        stop = threading.Event()

        def drive() -> None:  # someone driving by hand meanwhile: an event key
            while not stop.wait(0.1):
                session.put(keys.CMD_TELEOP.key("r0"), m.VelocityCommand(
                    t=0.0, vx=0.0, vy=0.0, wz=0.0).to_bytes())

        driver = threading.Thread(target=drive)
        driver.start()
        lidar.proc.send_signal(signal.SIGSTOP)  # frozen: its token lives a while, its scans stop
        try:
            frozen = doctor(router, "--require", "sim,lidar")
        finally:
            lidar.proc.send_signal(signal.SIGCONT)
            stop.set()
            driver.join()
    assert frozen.returncode == 1, frozen.stdout
    assert "PROBLEM: lidar/scan flows at 0.0 Hz, nominal 10 Hz" in frozen.stdout
    assert "not rate-checked: cmd/teleop (sent while someone drives)" in frozen.stdout


def test_echo_says_it_is_waiting_for_the_router() -> None:
    dead = f"tcp/127.0.0.1:{free_port()}"
    echo = subprocess.Popen([sys.executable, "-m", "services", "echo", "robot/r0/**",
                             "--connect", dead], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(echo.stderr), daemon=True)
    reader.start()
    try:
        until(lambda: any(f"waiting for the router at {dead}" in line for line in lines),
              lambda: "".join(lines), timeout_s=30)
    finally:
        echo.send_signal(signal.SIGINT)
        echo.wait(timeout=15)
        reader.join(timeout=5)


def test_doctor_never_says_ok_while_it_could_not_check_the_rates(router) -> None:
    """No sim on the bus: no clock, so no rate can be judged; that is said, not "ok"."""
    told = doctor(router, "--require", "")
    assert told.returncode == 0, told.stdout
    assert told.stdout.splitlines()[-1].startswith("no problem found, but not checked: the "
                                                   "sim's speed")
    assert "\nok\n" not in told.stdout
