"""``zencomp up``: run the router and every service as local child processes.

Each child is a fresh interpreter (``python -m services.<name>``), never a fork,
so no Zenoh session is ever shared across processes. Their output is prefixed
with the service name; a crashed one is restarted by the restart policy
(:mod:`services.up.supervisor`); Ctrl-C or SIGTERM stops them all within the grace period.
"""

from __future__ import annotations

import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from typing import TextIO

from services.core.registry import TASKS
from services.up.config import ServiceSpec, UpConfig
from services.up.given_up import GivenUp
from services.up.supervisor import USAGE_ERROR, Restarts
from shared.bus import PARENT_ENV, StopFlag
from shared.config import ConfigError
from shared.results import stack_key

log = logging.getLogger("zencomp.up")
TAIL_LINES = 15  # a crashed service's last lines, shown with the crash
# what the robot cannot be safe or move without: past its restart limit, the run stops;
# any other service past its limit is given up alone and everything else runs on
CRITICAL = ("router", "stack-bus", "sim")
ROUTERS = ("router", "stack-bus")  # stopped after every other service


def _pump(name: str, stream: TextIO, out: TextIO, lock: threading.Lock,
          tail: deque[str]) -> None:
    width = 10
    for line in stream:
        tail.append(line)
        with lock:
            out.write(f"{name:<{width}}| {line}")
            out.flush()


class Launcher:
    """Starts the children, relays their output, restarts crashed ones, stops them together."""

    def __init__(self, config: UpConfig, out: TextIO = sys.stdout) -> None:
        self.config = config
        self.out = out
        self.children: dict[str, subprocess.Popen] = {}
        self.specs = {spec.name: spec for spec in config.services()}
        self.tails: dict[str, deque[str]] = {}
        self.restarts = {name: Restarts(config.restart) for name in self.specs}
        self._lock = threading.Lock()
        self._pumps: list[threading.Thread] = []
        access = config.access
        self.given_up = GivenUp(config.listen, config.robot) if access is None else GivenUp(
            access.stack_endpoint, config.robot, access.role_file("supervisor"))

    def _spawn(self, spec: ServiceSpec) -> subprocess.Popen:
        env = {**os.environ, "PYTHONUNBUFFERED": "1", PARENT_ENV: str(os.getpid())}
        proc = subprocess.Popen(spec.command(), stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, env=env,
                                start_new_session=True)
        self.children[spec.name] = proc
        self.tails[spec.name] = tail = deque(maxlen=TAIL_LINES)
        pump = threading.Thread(target=_pump, args=(spec.name, proc.stdout, self.out,
                                                    self._lock, tail), daemon=True)
        pump.start()
        self._pumps.append(pump)
        return proc

    def start(self) -> None:
        for spec in self.specs.values():
            proc = self._spawn(spec)
            self.status(f"started {spec.name:<10} pid {proc.pid}")

    def status(self, text: str) -> None:
        with self._lock:
            self.out.write(f"{'zencomp':<10}| {text}\n")
            self.out.flush()

    def wait(self, stop: StopFlag | threading.Event) -> int:
        """Block until stop is set, the run ends or a service keeps failing; the exit code.

        A trial's evaluator that finishes cleanly ends the run, unless the stack
        stays up for the viewer (then the robot goes on and the page stays live).
        A service that exits 0 otherwise (the sim at its --duration) ends the run.
        A crashed service is restarted by the restart policy, or the run gives up.
        """
        evaluator = TASKS.get(self.config.task).service if self.config.behaviour else None
        watched = dict(self.children)
        due: dict[str, float] = {}  # crashed services and when to start them again
        while not stop.wait(0.1):
            now = time.monotonic()
            for name, at in list(due.items()):
                if now >= at:
                    del due[name]
                    watched[name] = proc = self._spawn(self.specs[name])
                    self.status(f"restarted {name} pid {proc.pid} "
                                f"({self.restarts[name].recent} in the last minute)")
            for name, proc in list(watched.items()):
                code = proc.poll()
                if code is None:
                    continue
                del watched[name]
                if code == 0:
                    self.status(f"{name} exited with code 0")
                    if name == evaluator and self.config.stays_up:
                        self.status(f"trial finished, results in {self.config.results}/latest-"
                                    f"{stack_key(self.config.robot, self.config.listen)}; the "
                                    "robot stays up for the viewer, Ctrl-C to stop")
                        continue
                    return 0
                time.sleep(0.05)  # let its pump take the last lines
                last = "".join(f"    {line}" for line in self.tails[name]) or "    (nothing)\n"
                self.status(f"{name} crashed with code {code}; its last lines:\n{last.rstrip()}")
                delay = self.restarts[name].delay_after_crash_s(now, code)
                if delay is None:
                    why = ("a usage error" if code == USAGE_ERROR else
                           f"{self.restarts[name].recent} restarts in the last minute"
                           if self.config.restart.mode != "no" else "--restart no")
                    if name in CRITICAL or (name == evaluator and not self.config.stays_up):
                        reason = ("the robot needs it" if name in CRITICAL
                                  else "the run ends with its trial")
                        self.status(f"giving up on {name} ({why}); {reason}, so the run stops")
                        return code if code > 0 else 1
                    self.status(f"giving up on {name} alone ({why}); everything else keeps "
                                "running (see zencomp doctor)")
                    if (trouble := self.given_up.announce(name, why)) is not None:
                        self.status(f"could not announce {name} as given up: {trouble}")
                    continue
                self.status(f"restarting {name} in {delay:g} s")
                due[name] = now + delay
        return 0

    def stop(self) -> None:
        """SIGTERM every service, then the router; SIGKILL what outlives the grace period."""
        self.given_up.close()
        others = [(n, p) for n, p in self.children.items()
                  if n not in ROUTERS and p.poll() is None]
        routers = [(n, p) for n, p in self.children.items() if n in ROUTERS and p.poll() is None]
        deadline = time.monotonic() + self.config.grace_s
        for group in (others, routers):
            for _, proc in group:
                proc.send_signal(signal.SIGTERM)
            for name, proc in group:
                self._wait_or_kill(name, proc, deadline)
        for pump in self._pumps:
            pump.join(timeout=1.0)
        self.status("all services stopped")

    def _wait_or_kill(self, name: str, proc: subprocess.Popen, deadline: float) -> None:
        try:
            proc.wait(timeout=max(0.05, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            self.status(f"{name} did not stop in time; killing it")
            proc.kill()
            proc.wait()


def run_up(config: UpConfig) -> int:
    """Start everything, wait for Ctrl-C, SIGTERM or the sim to finish, stop everything."""
    stop = StopFlag().install()  # its handler takes no lock (a signal may come mid-wait)
    if (access := config.access) is not None:
        try:
            access.prepare()
        except (ConfigError, OSError) as exc:
            sys.stderr.write(f"zencomp up: cannot make the stack's private folder: {exc}\n")
            return 2
    launcher = Launcher(config)
    try:
        launcher.start()
        launcher.status(f"world {config.world}, robot {config.robot}, router {config.listen};"
                        " Ctrl-C to stop")
        if access is not None:
            launcher.status(f"secured: anyone may watch and drive on {config.listen}; a "
                            f"trusted client of yours logs in with --zenoh-config "
                            f"{access.folder}/<role>.json5 (--open: no logins)")
        if (url := config.viewer_url()) is not None:
            launcher.status(f"viewer: open {url} (drive with W/S A/D Q/E, STOP or Esc)")
        code = launcher.wait(stop)
    finally:
        launcher.stop()
        if access is not None:  # this run's logins are of no use to anyone after it
            shutil.rmtree(access.folder, ignore_errors=True)
    return code
