"""Shared fixtures: seeded Hypothesis, free ports, real routers and service processes."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

ROOT = Path(__file__).resolve().parent.parent
settings.register_profile("zencomp", derandomize=True, deadline=None, max_examples=60)
settings.load_profile("zencomp")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Service:
    """A service started as a real child process (``python -m services.<name>``)."""

    def __init__(self, name: str, args: list[str], log_dir: Path) -> None:
        self.name = name
        self.log_path = log_dir / f"{name}-{time.monotonic_ns()}.log"
        self._log = self.log_path.open("w")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen([sys.executable, "-m", f"services.{name}", *args],
                                     stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                     cwd=ROOT)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def terminate(self, timeout_s: float = 10.0) -> float:
        """SIGTERM and wait; returns how long the exit took."""
        t0 = time.monotonic()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return time.monotonic() - t0

    def output(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()


@pytest.fixture
def services(tmp_path: Path) -> Iterator:
    """Factory for service processes; all are terminated at the end of the test."""
    started: list[Service] = []

    def start(name: str, *args: str) -> Service:
        svc = Service(name, list(args), tmp_path)
        started.append(svc)
        return svc

    yield start
    for svc in reversed(started):
        svc.terminate()


@pytest.fixture
def router(services) -> str:
    """A real Zenoh router on a free loopback port; returns its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    services("router", "--listen", endpoint)
    return endpoint


def client_config(endpoint: str):
    """A Zenoh client config for test code, multicast off (plain zenoh, no project code)."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "30000")  # a dead port fails, not hangs
    return conf
