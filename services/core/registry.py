"""Every task, sensor and controller zencomp knows, by name: one line each.

Entries name the object to load (``module:attribute``) and are imported on first
use, so listing names costs nothing and a campaign coordinator never loads physics.
Adding a part means writing its module and one line here.
"""

from __future__ import annotations

import difflib
import importlib
from typing import Any

from shared.config import ConfigError


class Registry:
    """Named, lazily imported entries of one kind."""

    def __init__(self, kind: str, entries: dict[str, str]) -> None:
        self.kind = kind
        self._targets = dict(entries)
        self._loaded: dict[str, Any] = {}

    def names(self) -> tuple[str, ...]:
        return tuple(self._targets)

    def check(self, name: str) -> str:
        """``name`` if registered, else a :class:`ConfigError` with a did-you-mean."""
        if name not in self._targets:
            hint = difflib.get_close_matches(name, self.names(), n=1)
            raise ConfigError(f"unknown {self.kind} {name!r}"
                              + (f"; did you mean {hint[0]!r}?" if hint else "")
                              + f" (known: {', '.join(self.names())})")
        return name

    def add(self, name: str, obj: Any) -> None:
        """Register an object made at run time (a plug-in, a test's part) under ``name``."""
        if name in self._targets:
            raise ConfigError(f"{self.kind} {name!r} is already registered")
        self._targets[name] = f"<added at run time>:{name}"
        self._loaded[name] = obj

    def remove(self, name: str) -> None:
        """Forget an entry added with :meth:`add`."""
        self._targets.pop(self.check(name))
        self._loaded.pop(name, None)

    def get(self, name: str) -> Any:
        """The registered object, imported on first use."""
        if name not in self._loaded:
            module, _, attribute = self._targets[self.check(name)].partition(":")
            self._loaded[name] = getattr(importlib.import_module(module), attribute)
        return self._loaded[name]


TASKS = Registry("task", {
    "coverage": "services.coverage.task:COVERAGE",
    "localise-static": "services.localiser.task:STATIC",
    "localise-moving": "services.localiser.task:MOVING",
    "localise-closed": "services.localiser.task:CLOSED",
    "doors": "services.doors.task:DOORS",
})
SENSORS = Registry("sensor", {
    "lidar": "services.lidar.sensor:LIDAR",
    "camera": "services.camera.sensor:CAMERA",
})
CONTROLLERS = Registry("controller", {
    "sweep": "services.controller.sweep:SWEEP",
    "idle": "services.controller.waypoints:IDLE",
    "waypoints": "services.controller.waypoints:WAYPOINTS",
    "doors": "services.controller.doors:DOORS",
    "plan": "services.controller.plan:PLAN",
    "crossing": "services.controller.crossing:CROSSING",
})
ESTIMATORS = Registry("estimator", {
    "localiser": "services.localiser.node:LOCALISER",
})

