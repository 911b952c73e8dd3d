"""The zencomp command line: keys, up (embedded launcher) and echo, as real processes."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from shared import keys
from tests.conftest import ROOT, free_port

pytestmark = pytest.mark.integration


def zencomp(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "services", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def test_keys_lists_every_topic_with_units() -> None:
    out = subprocess.run([sys.executable, "-m", "services", "keys"], cwd=ROOT, text=True,
                         capture_output=True, check=True).stdout
    for topic in keys.TOPICS:
        assert topic.key("<id>") in out
    assert "rad/s" in out and "m/s" in out
    md = subprocess.run([sys.executable, "-m", "services", "keys", "--markdown"], cwd=ROOT,
                        text=True, capture_output=True, check=True).stdout
    assert md == keys.key_table_markdown()


def test_up_runs_everything_and_stops_by_itself_with_duration(zencomp_up) -> None:
    up = zencomp_up("--world", "box1", "--behaviour", "none", "--no-viewer", "--duration",
                    "3", "--speed", "2")
    echo = zencomp("echo", "robot/r0/lidar/scan", "--count", "2", "--connect", up.endpoint)
    echo_out, _ = echo.communicate(timeout=30)
    code = up.wait(30)
    out = up.output()
    assert code == 0, out
    for name in ("router", "sim", "lidar"):
        assert f"started {name}" in out
    assert "reached 3.0 s of sim time" in out
    assert out.rstrip().endswith("all services stopped")
    assert "did not stop in time" not in out
    lines = [ln for ln in echo_out.splitlines() if ln.startswith("robot/r0/lidar/scan:")]
    assert len(lines) == 2 and "points, float32 x y z" in lines[0]


def test_up_stops_all_services_within_3_s_of_sigterm(zencomp_up) -> None:
    up = zencomp_up("--viewer-port", str(free_port()))
    echo = zencomp("echo", "robot/r0/sim/clock", "--count", "1", "--connect", up.endpoint)
    echo.communicate(timeout=30)  # everything is up once a clock tick arrives
    t0 = time.monotonic()
    up.proc.send_signal(signal.SIGTERM)
    up.wait(10)
    took = time.monotonic() - t0
    out = up.output()
    assert took < 3.0, out
    assert "all services stopped" in out and "did not stop in time" not in out


def test_up_rejects_an_unknown_world_with_a_hint(zencomp_up) -> None:
    up = zencomp_up("--world", "box3", listen=False)
    assert up.wait(30) == 2
    assert "did you mean" in up.output()


def test_router_on_a_busy_port_fails_with_a_clear_error(services) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    first = services("router", "--listen", endpoint)
    time.sleep(1.0)
    second = subprocess.run([sys.executable, "-m", "services.router", "--listen", endpoint],
                            cwd=ROOT, text=True, capture_output=True, timeout=30)
    assert second.returncode == 2
    assert "cannot start the router" in second.stderr
    assert first.alive()
