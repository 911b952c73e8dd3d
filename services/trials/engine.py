"""Engines: how a trial is simulated, the physics step and the LiDAR's ray caster.

``fast`` (the default) steps the physics at 120 Hz and casts LiDAR rays with the
exact numpy box caster; ``reference`` is the first implementation, 240 Hz and
PyBullet's ray test, kept to check the fast one against and to rerun old results.
Both hit the same rays within a millimetre and keep wall penetration under 5 mm.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from shared.config import ConfigError


@dataclass(frozen=True)
class Engine:
    """The simulation settings that a trial's result depends on, besides its spec."""

    physics_hz: int
    lidar_caster: str

    def sensor_config(self, config_type: type) -> Any:
        """A sensor's default config, with this engine's ray caster if it casts rays."""
        config = config_type()
        if any(f.name == "caster" for f in dataclasses.fields(config)):
            config = dataclasses.replace(config, caster=self.lidar_caster)
        return config


ENGINES = {"fast": Engine(physics_hz=120, lidar_caster="boxes"),
           "reference": Engine(physics_hz=240, lidar_caster="pybullet")}
DEFAULT_ENGINE = "fast"


def engine(name: str) -> Engine:
    """The engine called ``name``; a :class:`ConfigError` naming the choices if none is."""
    if name not in ENGINES:
        raise ConfigError(f"no engine {name!r}; use one of {', '.join(ENGINES)}")
    return ENGINES[name]
