"""Shared fixtures: seeded Hypothesis, free ports, real routers and service processes."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import core as hypothesis_core
from hypothesis import settings

ROOT = Path(__file__).resolve().parent.parent
FAULT_MARK = "handling one message failed"  # what shared.faults logs for each such error
# Property tests run on fixed examples (derandomized) unless ZENCOMP_HYPOTHESIS_SEED is set:
# then on that seed's draws, printed in the header so a failure can be replayed. CI runs
# them on a fresh seed (see .ci/run).
HYPOTHESIS_SEED = os.environ.get("ZENCOMP_HYPOTHESIS_SEED", "")
settings.register_profile("zencomp", derandomize=not HYPOTHESIS_SEED, deadline=None,
                          max_examples=60, database=None)
settings.load_profile("zencomp")
if HYPOTHESIS_SEED:
    hypothesis_core.global_force_seed = int(HYPOTHESIS_SEED)


def pytest_report_header(config) -> str:
    if HYPOTHESIS_SEED:
        return (f"hypothesis: seed {HYPOTHESIS_SEED} (replay a failure with "
                f"ZENCOMP_HYPOTHESIS_SEED={HYPOTHESIS_SEED})")
    return "hypothesis: fixed examples (derandomized)"


def pytest_collection_modifyitems(config, items) -> None:
    """The Docker tests run last: CI builds their image while the other tests run."""
    items.sort(key=lambda item: item.get_closest_marker("docker") is not None)


def live_results(parent: Path, name: str = "coverage") -> list[tuple[Path, dict]]:
    """Each live trial's folder and result under ``parent``, oldest first (never ``latest``)."""
    return [(f, json.loads((f / f"{name}.json").read_text()))
            for f in sorted(parent.iterdir()) if f.is_dir() and not f.is_symlink()
            and (f / f"{name}.json").exists()]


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


def check_no_errors(request: pytest.FixtureRequest, outputs: dict[str, str]) -> None:
    """Fail the test if a live service counted an error it did not expect.

    An exception while handling one message is dropped and counted by the service (it
    goes on), but it is still a bug; tests that provoke one on purpose say so with
    ``@pytest.mark.expect_errors``.
    """
    if request.node.get_closest_marker("expect_errors") is not None:
        return
    failed = {name: [line for line in text.splitlines() if FAULT_MARK in line]
              for name, text in outputs.items()}
    failed = {name: lines for name, lines in failed.items() if lines}
    if failed:
        pytest.fail("a service counted an unexpected error while handling a message:\n"
                    + "\n".join(f"{name}: {lines[0]}" for name, lines in failed.items())
                    + "\n" + "\n".join(outputs[name][-3000:] for name in failed))


@pytest.fixture
def services(tmp_path: Path, request: pytest.FixtureRequest) -> Iterator:
    """Factory for service processes; all are terminated at the end of the test."""
    started: list[Service] = []

    def start(name: str, *args: str) -> Service:
        svc = Service(name, list(args), tmp_path)
        started.append(svc)
        return svc

    yield start
    for svc in reversed(started):
        svc.terminate()
    check_no_errors(request, {f"{svc.name} ({svc.log_path.name})": svc.output()
                              for svc in started})


@pytest.fixture
def router(services) -> str:
    """A real Zenoh router on a free loopback port; returns its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    services("router", "--listen", endpoint)
    return endpoint


def client_config(endpoint: str, timeout_ms: int = 60000):
    """A Zenoh client config for test code, multicast off (plain zenoh, no project code)."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", str(timeout_ms))  # a dead port fails, not hangs
    return conf


class Up:
    """A real ``zencomp up`` in a process group of its own, its output lines collected.

    :meth:`close` asks it to stop (SIGTERM) and then kills whatever is left of the group,
    so a failing test never leaves services running behind it.
    """

    def __init__(self, *args: str, listen: bool = True) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        command = [sys.executable, "-m", "services", "up", *args]
        if listen:
            command += ["--zenoh-listen", self.endpoint]
        self.proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True,
                                     start_new_session=True,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(self.proc.stdout),
                                        daemon=True)
        self._reader.start()

    def output(self) -> str:
        return "".join(self.lines)

    def wait(self, timeout_s: float) -> int:
        """Until ``up`` exits by itself; its exit code."""
        code = self.proc.wait(timeout=timeout_s)
        self._reader.join(timeout=5)
        return code

    def pid(self, name: str, after: int = 0) -> int:
        """The pid of the newest start of service ``name`` (waits for it up to 60 s)."""
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            pids = [int(m[1]) for line in self.lines[after:] if (m := re.search(
                rf"(?:started|restarted) {name}\s+pid (\d+)", line))]
            if pids:
                return pids[-1]
            time.sleep(0.05)
        raise TimeoutError(f"{name} never started: {self.output()}")

    def close(self, timeout_s: float = 20.0) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout=timeout_s)
        with contextlib.suppress(ProcessLookupError):  # anything the launcher left behind
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait()
        self._reader.join(timeout=5)


@pytest.fixture
def zencomp_up(request: pytest.FixtureRequest) -> Iterator:
    """Factory for ``zencomp up`` processes; each one's whole group is gone after the test."""
    started: list[Up] = []

    def start(*args: str, listen: bool = True) -> Up:
        up = Up(*args, listen=listen)
        started.append(up)
        return up

    yield start
    for up in reversed(started):
        up.close()
    check_no_errors(request, {f"zencomp up {i}": up.output() for i, up in enumerate(started)})
