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
from dataclasses import dataclass, field
from typing import TextIO

from services.core.registry import CONTROLLERS, TASKS
from services.up.access import StackAccess, private_root
from services.up.given_up import GivenUp
from services.up.stack import COMMON, task_services
from services.up.supervisor import USAGE_ERROR, RestartPolicy, Restarts
from shared.access import SERVICE_ROLES
from shared.bus import PARENT_ENV, StopFlag
from shared.config import ConfigError
from shared.keys import DEFAULT_ROBOT_ID, DEFAULT_ROUTER_ENDPOINT
from shared.results import stack_key
from shared.world_loader import DEFAULT_WORLD

log = logging.getLogger("zencomp.up")
TAIL_LINES = 15  # a crashed service's last lines, shown with the crash
# what the robot cannot be safe or move without: past its restart limit, the run stops;
# any other service past its limit is given up alone and everything else runs on
CRITICAL = ("router", "stack-bus", "sim")
ROUTERS = ("router", "stack-bus")  # stopped after every other service


@dataclass(frozen=True)
class ServiceSpec:
    """One child: the name it runs under, its module and its arguments."""

    name: str
    module: str
    args: tuple[str, ...]

    def command(self) -> list[str]:
        return [sys.executable, "-m", f"services.{self.module}", *self.args]


@dataclass(frozen=True)
class UpConfig:
    """What ``zencomp up`` starts and how."""

    world: str = DEFAULT_WORLD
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
    record: str = ""  # an MCAP file to record robot/** into while the stack runs
    open_bus: bool = False  # True: one router, no logins, anyone may put anything
    ros2: bool = False  # also run the ROS 2 bridge (services.ros2)
    ros_domain: int = 0
    ros_namespace: str = "/"
    grace_s: float = 3.0
    restart: RestartPolicy = field(default_factory=RestartPolicy)
    extra: dict[str, tuple[str, ...]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.speed < 0 or self.duration_s < 0:
            raise ConfigError("speed and duration must be >= 0")
        if self.controller:  # checked here, so a bad file fails before anything starts
            from services.core.plugins import load_class, parse_ref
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

    @property
    def sim_duration_s(self) -> float:
        """The sim runs until stopped in a trial (its evaluator ends it), else --duration."""
        return 0.0 if self.behaviour else self.duration_s

    @property
    def trial_duration_s(self) -> float:
        return self.duration_s or TASKS.get(self.task).duration_s

    @property
    def needs_localiser(self) -> bool:
        """Whether the built-in controller reads the localiser's estimate (``plan``)."""
        if self.behaviour is None or self.controller:
            return False
        return "localiser" in getattr(CONTROLLERS.get(self.behaviour).build, "needs", ())

    @property
    def initial(self) -> str:
        """The localiser's initial estimate for the sim's --start."""
        return {"default": "start", "random": "unknown"}.get(self.start, self.start)

    @property
    def access(self) -> StackAccess | None:
        """The secured stack's private folder and endpoints; None on an open bus (``--open``,
        or ``--no-router``: a router of someone else's)."""
        if self.open_bus or not self.router:
            return None
        return StackAccess(private_root() / stack_key(self.robot, self.listen), self.listen)

    def services(self) -> list[ServiceSpec]:
        """The children, in start order, from the stack description (:mod:`services.up.stack`)."""
        access = self.access
        connect = ("--mode", "client", "--connect",
                   access.stack_endpoint if access else self.listen)
        specs = []
        for service, name in task_services(self.task, autonomous=self.behaviour is not None,
                                           localiser=self.localiser or self.needs_localiser,
                                           viewer=self.viewer,
                                           record=bool(self.record), ros2=self.ros2):
            if name == "router" and not self.router:
                continue  # one is already running at --zenoh-listen
            if name == "router" and access is not None:
                specs += [ServiceSpec(n, "router", args) for n, args in access.routers()]
                continue
            settings = service.settings if name == "router" else (*COMMON, *service.settings)
            values = [(s.flag, getattr(self, s.field)) for s in settings]
            args = tuple(f"{flag}={value}" for flag, value in values
                         if value not in (None, ""))
            login = ("--zenoh-config", str(access.role_file(SERVICE_ROLES[service.module]))) \
                if access is not None and name != "router" else ()
            specs.append(ServiceSpec(name, service.module,
                                     (() if name == "router" else connect + login) + args
                                     + self.extra.get(name, ())))
        return specs

    @property
    def stays_up(self) -> bool:
        """Whether the stack outlives its trial: with the viewer on and no --duration."""
        return self.viewer and self.duration_s == 0

    def viewer_url(self) -> str | None:
        if not self.viewer:
            return None
        host = "127.0.0.1" if self.viewer_bind in ("0.0.0.0", "::") else self.viewer_bind
        return f"http://{host}:{self.viewer_port}/"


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
