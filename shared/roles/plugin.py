"""The controller plug-in interface: what a controller sees each period and what it returns.

A controller is any class built as ``Class(config, rng)`` (``config`` a dict of
its settings, ``rng`` a seeded ``numpy.random.Generator``) with a method
``step(obs) -> Command`` called once per control period (0.1 s of sim time).
It may name the sources it needs (``needs``, the first one paces it; default
``("lidar", "odom")``), say per source whether it wants it right now (``wants``,
so a trial need not render a camera nobody looks at) and free resources in
``close()``. Everything is SI and REP-103 (x forward, y left, yaw counter-clockwise).
The built-in controllers are plug-ins like any other.
"""

from __future__ import annotations

import math
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any, Protocol

import numpy as np

from shared import keys
from shared import messages as m
from shared.config import ConfigError
from shared.images import decode_image
from shared.lidar_filters import preprocess
from shared.robot import Twist
from shared.roles.controller import Decision
from shared.schedule import CONTROL_PERIOD_S

SOURCES: dict[str, keys.Topic] = {"lidar": keys.SCAN, "odom": keys.ODOM,
                                   "camera": keys.CAMERA_IMAGE,
                                   "localiser": keys.LOCALISER_POSE}
SOURCE_OF = {topic: name for name, topic in SOURCES.items()}
DEFAULT_NEEDS = ("lidar", "odom")
# the base clamps to its own limits (1.5 m/s, 4 rad/s); beyond these a value is a slip of
# units (mm/s, degrees) or a bug, and the trial stops with the field named
SANE_LINEAR_MPS = 10.0
SANE_ANGULAR_RADPS = 60.0


class ControllerError(RuntimeError):
    """A controller failed: it raised, or its command was unusable (the message says which).

    ``details`` holds the traceback of the controller's own exception, if any. A trial
    that meets one ends as failed with both in its result.
    """

    def __init__(self, message: str, details: str = "") -> None:
        super().__init__(message)
        self.details = details


@dataclass(frozen=True)
class Command:
    """A velocity in the robot frame, and optionally what to show about it."""

    vx: float = 0.0   # m/s forward
    vy: float = 0.0   # m/s leftward
    wz: float = 0.0   # rad/s counter-clockwise
    state: str = ""   # published on controller/state when not empty
    markers: m.ControllerMarkers | None = None  # published on controller/markers


class Observation:
    """What the controller sees at sim time ``t``; sources it did not ask for are None."""

    def __init__(self, t: float, latest: Mapping[keys.Topic, m.Message]) -> None:
        self.t = t
        self.scan: m.LidarScan | None = latest.get(keys.SCAN)
        self.odom: m.Odometry | None = latest.get(keys.ODOM)
        self.camera: m.CameraImage | None = latest.get(keys.CAMERA_IMAGE)
        self.localiser: m.LocaliserPose | None = latest.get(keys.LOCALISER_POSE)

    @property
    def raw_points(self) -> np.ndarray:
        """Every LiDAR hit, (n, 3) float32 x y z in metres, robot frame (z up from the floor)."""
        return self.scan.points if self.scan is not None else np.zeros((0, 3), np.float32)

    @cached_property
    def points(self) -> np.ndarray:
        """The hits filtered as the original did: 12 m cap, nearest per 0.01 rad, no strays."""
        return preprocess(np.asarray(self.raw_points, float))

    def image(self) -> np.ndarray | None:
        """The camera panorama as a BGR (height, width, 3) uint8 array (column 0: behind, left)."""
        if self.camera is None:
            return None
        return decode_image(self.camera)


class ControllerPlugin(Protocol):
    """What a controller class provides (``needs``, ``wants`` and ``close`` are optional)."""

    def step(self, obs: Observation) -> Command | tuple[float, float, float]: ...


def _checked(name: str, out: Any) -> Command:
    if isinstance(out, tuple | list) and len(out) == 3:
        out = Command(*out)
    if not isinstance(out, Command | Twist):
        raise ControllerError(f"{name}.step returned {type(out).__name__}; return a "
                              "Command(vx, vy, wz) or a (vx, vy, wz) tuple")
    for field, sane, unit in (("vx", SANE_LINEAR_MPS, "m/s"), ("vy", SANE_LINEAR_MPS, "m/s"),
                              ("wz", SANE_ANGULAR_RADPS, "rad/s")):
        value = getattr(out, field)
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            raise ControllerError(f"{name}.step returned {field}={value!r}: not a number")
        if not math.isfinite(value) or abs(value) > sane:
            raise ControllerError(f"{name}.step returned {field}={value} {unit}: it must be "
                                  f"finite and within ±{sane:g} {unit}")
    return out if isinstance(out, Command) else Command(out.vx, out.vy, out.wz)


class PluginController:
    """Runs a plug-in as a controller part: builds observations, checks commands, times steps."""

    def __init__(self, plugin: ControllerPlugin, name: str | None = None) -> None:
        self.plugin, self.name = plugin, name or type(plugin).__name__
        needs = tuple(getattr(plugin, "needs", DEFAULT_NEEDS))
        unknown = [n for n in needs if n not in SOURCES]
        if not needs or unknown:
            raise ConfigError(f"{self.name}.needs = {needs!r}: name sources among "
                              f"{', '.join(SOURCES)} (the first one paces it)")
        self.inputs = tuple(SOURCES[n] for n in needs)
        self.period_s = float(getattr(plugin, "period_s", CONTROL_PERIOD_S))
        self.steps, self.step_s, self.slowest_s = 0, 0.0, 0.0
        self.state_s: dict[str, float] = {}  # sim time per state's first word (LANE, LOST...)
        self._wants = getattr(plugin, "wants", None)

    def wants(self, topic: keys.Topic) -> bool:
        return True if self._wants is None else bool(self._wants(SOURCE_OF[topic]))

    def step(self, t: float, latest: Mapping[keys.Topic, m.Message]) -> Decision:
        t0 = time.perf_counter()
        try:
            out = self.plugin.step(Observation(t, latest))
        except Exception as exc:  # the controller's own code: reported, not crashed on
            raise ControllerError(f"{self.name}.step raised {type(exc).__name__} at "
                                  f"t={t:.2f} s: {exc}", traceback.format_exc()) from exc
        took = time.perf_counter() - t0
        cmd = _checked(self.name, out)
        self.steps, self.step_s = self.steps + 1, self.step_s + took
        self.slowest_s = max(self.slowest_s, took)
        messages: list = []
        if cmd.state:
            word = cmd.state.split(maxsplit=1)[0]
            self.state_s[word] = self.state_s.get(word, 0.0) + self.period_s
            messages.append((keys.CONTROLLER_STATE, m.ControllerState(
                t=t, state=cmd.state, vx=cmd.vx, vy=cmd.vy, wz=cmd.wz)))
        if cmd.markers is not None:
            messages.append((keys.CONTROLLER_MARKERS, cmd.markers))
        return Decision(Twist(cmd.vx, cmd.vy, cmd.wz), tuple(messages))

    def timing(self) -> dict:
        """Wall time per step, for reporting controllers slower than their period."""
        mean = self.step_s / max(1, self.steps)
        return {"steps": self.steps, "ms_per_step_mean": round(mean * 1e3, 3),
                "ms_per_step_max": round(self.slowest_s * 1e3, 3),
                "slower_than_period": mean > self.period_s}

    def report(self) -> dict:
        """What the plug-in says of its trial (its ``report()``, if it has one), for
        the result."""
        report = getattr(self.plugin, "report", None)
        out = report() if report is not None else {}
        return dict(out) if isinstance(out, dict) else {}

    def close(self) -> None:
        close = getattr(self.plugin, "close", None)
        if close is not None:
            close()


def built_in(cls: type) -> Any:
    """A ``ControllerKind`` builder for a plug-in class built as ``cls(params, rng, world)``."""
    def build(params: Any, rng: np.random.Generator, world: Any) -> PluginController:
        return PluginController(cls(params, rng, world))
    build.needs = tuple(getattr(cls, "needs", DEFAULT_NEEDS))  # what it reads, unbuilt
    return build
