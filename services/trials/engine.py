"""Engines: how a trial is simulated, the physics step and the LiDAR's ray caster.

``fast`` (the default) steps PyBullet at 120 Hz and casts LiDAR rays with the exact
numpy box caster; ``reference`` is the first implementation, 240 Hz and PyBullet's ray
test, kept to check the others against and to rerun old results. Both hit the same rays
within a millimetre and keep wall penetration under 5 mm. ``kinematic`` has no physics
solver: the base's model at 120 Hz and exact contact geometry
(:mod:`services.sim.kinematic`), with the box caster.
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
    solver: str = "pybullet"  # or "kinematic": what moves the body and finds its contacts

    def simulator(self, world, seed: int, start):
        """A fresh simulator of ``world`` for this engine (close it, or use it in a with)."""
        from services.sim.drive import SimConfig
        config = SimConfig(physics_hz=self.physics_hz)
        if self.solver == "kinematic":
            from services.sim.kinematic import KinematicSimulator
            return KinematicSimulator(world, config, seed=seed, start=start)
        from services.sim.simulator import Simulator
        return Simulator(world, config, seed=seed, start=start)

    def sensor_config(self, config_type: type) -> Any:
        """A sensor's default config, with this engine's ray caster if it casts rays."""
        config = config_type()
        if any(f.name == "caster" for f in dataclasses.fields(config)):
            config = dataclasses.replace(config, caster=self.lidar_caster)
        return config


ENGINES = {"fast": Engine(physics_hz=120, lidar_caster="boxes"),
           "reference": Engine(physics_hz=240, lidar_caster="pybullet"),
           "kinematic": Engine(physics_hz=120, lidar_caster="boxes", solver="kinematic")}
DEFAULT_ENGINE = "fast"


def engine(name: str) -> Engine:
    """The engine called ``name``; a :class:`ConfigError` naming the choices if none is."""
    if name not in ENGINES:
        raise ConfigError(f"no engine {name!r}; use one of {', '.join(ENGINES)}")
    return ENGINES[name]
