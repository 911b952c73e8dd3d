"""``zencomp up``: run the router and every service as local child processes.

Each child is a fresh interpreter (``python -m services.<name>``), never a fork,
so no Zenoh session is ever shared across processes. Their output is prefixed
with the service name; Ctrl-C or SIGTERM stops them all within the grace period.
"""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import TextIO

from services.registry import CONTROLLERS, TASKS
from shared.config import ConfigError
from shared.keys import DEFAULT_ROBOT_ID, DEFAULT_ROUTER_ENDPOINT

log = logging.getLogger("zencomp.up")


@dataclass(frozen=True)
class ServiceSpec:
    """One child: its name and its ``python -m`` arguments."""

    name: str
    args: tuple[str, ...]

    def command(self) -> list[str]:
        return [sys.executable, "-m", f"services.{self.name}", *self.args]


@dataclass(frozen=True)
class UpConfig:
    """What ``zencomp up`` starts and how."""

    world: str = "box1"
    seed: int = 0
    speed: float = 1.0
    duration_s: float = 0.0
    robot: str = DEFAULT_ROBOT_ID
    listen: str = DEFAULT_ROUTER_ENDPOINT
    router: bool = True
    start: str = "default"
    task: str | None = None  # default: the task whose controller is the behaviour, or coverage
    behaviour: str | None = "sweep"  # None: a bare robot to drive by hand
    controller: str = ""             # a plug-in FILE.py:Class driving instead of the behaviour
    controller_config: str = ""
    preset: str | None = None
    localiser: bool = False
    viewer: bool = True
    viewer_bind: str = "127.0.0.1"
    viewer_port: int = 8080
    results: str = "results/live"
    grace_s: float = 3.0
    extra: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.speed < 0 or self.duration_s < 0:
            raise ConfigError("speed and duration must be >= 0")
        if self.controller:  # checked here, so a bad file fails before anything starts
            from services.controller.plugins import load_class, parse_ref
            ref = parse_ref(self.controller)
            if ref.is_plugin:
                load_class(ref.path, ref.name)
            object.__setattr__(self, "controller", ref.spec if ref.is_plugin else
                               f"{ref.name}:{ref.preset}")
            if self.behaviour is None:
                object.__setattr__(self, "behaviour", TASKS.get(self.task or "coverage")
                                   .controller)
        if not 0 <= self.viewer_port < 65536:
            raise ConfigError(f"viewer port {self.viewer_port}: use 0 to 65535")
        if self.task is None:
            mine = [t for t in TASKS.names() if TASKS.get(t).controller == self.behaviour]
            object.__setattr__(self, "task", mine[0] if mine else "coverage")
        TASKS.check(self.task)
        if self.behaviour is not None and self.preset is not None:
            CONTROLLERS.get(CONTROLLERS.check(self.behaviour)).preset(self.preset)

    def services(self) -> list[ServiceSpec]:
        connect = ("--mode", "client", "--connect", self.listen, "--robot", self.robot)
        common = (*connect, "--world", self.world, "--seed", str(self.seed))
        specs = []
        if self.router:
            specs.append(ServiceSpec("router", ("--listen", self.listen)))
        sim_duration = 0.0 if self.behaviour else self.duration_s
        specs.append(ServiceSpec("sim", (*common, "--speed", str(self.speed),
                                         f"--start={self.start}", "--duration",
                                         str(sim_duration))))
        task = TASKS.get(self.task)
        specs += [ServiceSpec(sensor, common) for sensor in task.sensors]
        estimators = set(task.estimators if self.behaviour else ())
        estimators |= {"localiser"} if self.localiser else set()
        initial = {"default": "start", "random": "unknown"}.get(self.start, self.start)
        specs += [ServiceSpec(name, (*common, f"--initial={initial}"))
                  for name in sorted(estimators)]
        if self.behaviour:  # an autonomous trial: it ends when the evaluator does
            preset = ("--preset", self.preset) if self.preset else ()
            plugin = (("--controller", self.controller) if self.controller else ())
            plugin += (("--controller-config", self.controller_config)
                       if self.controller_config else ())
            specs.append(ServiceSpec("controller", (*common, "--behaviour", self.behaviour,
                                                    *preset, *plugin)))
            specs.append(ServiceSpec(task.service, (
                *common, "--task", task.name,
                "--duration", str(self.duration_s or task.duration_s), "--out", self.results)))
        if self.viewer:
            specs.append(ServiceSpec("viewer", (*common, "--bind", self.viewer_bind,
                                                "--port", str(self.viewer_port))))
        return [ServiceSpec(s.name, s.args + self.extra.get(s.name, ())) for s in specs]

    @property
    def stays_up(self) -> bool:
        """Whether the stack outlives its trial: with the viewer on and no --duration."""
        return self.viewer and self.duration_s == 0

    def viewer_url(self) -> str | None:
        if not self.viewer:
            return None
        host = "127.0.0.1" if self.viewer_bind in ("0.0.0.0", "::") else self.viewer_bind
        return f"http://{host}:{self.viewer_port}/"


def _pump(name: str, stream: TextIO, out: TextIO, lock: threading.Lock) -> None:
    width = 10
    for line in stream:
        with lock:
            out.write(f"{name:<{width}}| {line}")
            out.flush()


class Launcher:
    """Starts the children, relays their output, and stops them together."""

    def __init__(self, config: UpConfig, out: TextIO = sys.stdout) -> None:
        self.config = config
        self.out = out
        self.children: dict[str, subprocess.Popen] = {}
        self._lock = threading.Lock()
        self._pumps: list[threading.Thread] = []

    def start(self) -> None:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        for spec in self.config.services():
            proc = subprocess.Popen(spec.command(), stdout=subprocess.PIPE,
                                    stderr=subprocess.STDOUT, text=True, env=env,
                                    start_new_session=True)
            self.children[spec.name] = proc
            pump = threading.Thread(target=_pump, args=(spec.name, proc.stdout, self.out,
                                                        self._lock), daemon=True)
            pump.start()
            self._pumps.append(pump)
            self.status(f"started {spec.name:<10} pid {proc.pid}")

    def status(self, text: str) -> None:
        with self._lock:
            self.out.write(f"{'zencomp':<10}| {text}\n")
            self.out.flush()

    def wait(self, stop: threading.Event) -> int:
        """Block until stop is set or a child exits; returns the first failing code.

        A trial's evaluator that finishes cleanly ends the run, unless the stack
        stays up for the viewer (then the robot goes on and the page stays live).
        """
        evaluator = TASKS.get(self.config.task).service if self.config.behaviour else None
        watched = dict(self.children)
        while not stop.wait(0.2):
            for name, proc in list(watched.items()):
                code = proc.poll()
                if code is None:
                    continue
                self.status(f"{name} exited with code {code}")
                if code == 0 and name == evaluator and self.config.stays_up:
                    self.status(f"trial finished, results in {self.config.results}; the "
                                "robot stays up for the viewer, Ctrl-C to stop")
                    del watched[name]
                    continue
                return code
        return 0

    def stop(self) -> None:
        """SIGTERM every service, then the router; SIGKILL what outlives the grace period."""
        router = self.children.get("router")
        others = [(n, p) for n, p in self.children.items()
                  if p is not router and p.poll() is None]
        deadline = time.monotonic() + self.config.grace_s
        for _, proc in others:
            proc.send_signal(signal.SIGTERM)
        for name, proc in others:
            self._wait_or_kill(name, proc, deadline)
        if router is not None and router.poll() is None:
            router.send_signal(signal.SIGTERM)
            self._wait_or_kill("router", router, deadline)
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
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    launcher = Launcher(config)
    try:
        launcher.start()
        launcher.status(f"world {config.world}, robot {config.robot}, router {config.listen};"
                        " Ctrl-C to stop")
        if (url := config.viewer_url()) is not None:
            launcher.status(f"viewer: open {url} (drive with W/S A/D Q/E, STOP or Esc)")
        code = launcher.wait(stop)
    finally:
        launcher.stop()
    return code
