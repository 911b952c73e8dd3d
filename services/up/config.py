"""What ``zencomp up`` starts: its settings (:class:`UpConfig`) and each child's command.

Pure: the children come from the stack description (:mod:`services.up.stack`); on the
default, secured bus each logs in as its role (:mod:`services.up.access`).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

from services.core.registry import CONTROLLERS, TASKS
from services.up.access import StackAccess, private_root
from services.up.stack import COMMON, task_services
from services.up.supervisor import RestartPolicy
from shared.access import SERVICE_ROLES
from shared.config import ConfigError
from shared.keys import DEFAULT_ROBOT_ID, DEFAULT_ROUTER_ENDPOINT
from shared.results import stack_key
from shared.world_loader import DEFAULT_WORLD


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
