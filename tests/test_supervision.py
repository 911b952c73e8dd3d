"""``zencomp up`` restarts crashed services with backoff, and gives up past its limit."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from services.supervisor import RestartPolicy, Restarts
from shared.config import ConfigError
from tests.conftest import ROOT, client_config, free_port


def test_backoff_doubles_to_its_cap_and_the_limit_holds_per_minute() -> None:
    r = Restarts(RestartPolicy(max_per_minute=6))
    assert [r.crashed(float(k), -9) for k in range(6)] == [0.5, 1.0, 2.0, 4.0, 8.0, 8.0]
    assert r.crashed(6.0, -9) is None            # a seventh crash within the minute
    assert r.crashed(63.0, 1) == 4.0  # those at 0-2 s left the minute; 3-5 s are in it
    fresh = Restarts(RestartPolicy())
    assert fresh.crashed(0.0, 2) is None         # a usage error would fail again
    assert Restarts(RestartPolicy(mode="no")).crashed(0.0, -9) is None
    with pytest.raises(ConfigError, match="on-failure or no"):
        RestartPolicy(mode="always")


class Up:
    """A real ``zencomp up`` whose output lines are collected as they come."""

    def __init__(self, *args: str) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "services", "up", "--world", "box1", "--behaviour", "none",
             "--no-viewer", "--zenoh-listen", self.endpoint, *args], cwd=ROOT,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True)
        self.lines: list[str] = []
        threading.Thread(target=lambda: self.lines.extend(self.proc.stdout), daemon=True).start()

    def pid(self, name: str, after: int = 0) -> int:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            pids = [int(m[1]) for line in self.lines[after:] if (m := re.search(
                rf"(?:started|restarted) {name}\s+pid (\d+)", line))]
            if pids:
                return pids[-1]
            time.sleep(0.05)
        raise TimeoutError(f"{name} never started: {''.join(self.lines)}")

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=20)


@pytest.mark.integration
def test_a_killed_service_is_restarted_and_its_data_resumes_within_3_s() -> None:
    up = Up()
    scans: list[float] = []
    try:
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
        out = "".join(up.lines)
        assert "lidar crashed with code -9; its last lines:" in out
        assert re.search(r"restarted lidar pid \d+ \(1 in the last minute\)", out)
        assert up.proc.poll() is None  # the rest kept running
    finally:
        up.close()


@pytest.mark.integration
def test_past_the_restart_limit_up_gives_up_naming_the_service() -> None:
    up = Up("--restart-limit", "1")
    try:
        first = up.pid("lidar")
        time.sleep(2.0)
        os.kill(first, signal.SIGKILL)
        mark = len(up.lines)
        second = up.pid("lidar", after=mark)
        assert second != first
        time.sleep(1.0)
        os.kill(second, signal.SIGKILL)
        code = up.proc.wait(timeout=30)
        out = "".join(up.lines)
        assert code != 0
        assert "giving up on lidar (1 restarts in the last minute)" in out
        assert "all services stopped" in out
    finally:
        up.close()
