"""The estimator role: a node that turns sensor messages into estimates (a localiser).

An estimator is any :class:`~shared.roles.node.Node`; what the role adds is how it is
built: from the world, its preset's parameters, its own random stream and, when the
trial knows it, the robot's true start (from which it may draw its initial guess).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from shared.config import ConfigError
from shared.geometry import Pose2D
from shared.roles.node import Node
from shared.world import World


@dataclass(frozen=True)
class EstimatorKind:
    """A registered estimator: its presets and how to build its node."""

    name: str
    presets: Mapping[str, Any]
    build: Callable[[World, Any, np.random.Generator, Pose2D | None], Node]  # in a trial
    default_preset: str
    build_live: Callable[[World, Any, np.random.Generator, Pose2D | None], Node] | None = None

    def preset(self, name: str) -> Any:
        if name not in self.presets:
            raise ConfigError(f"{self.name} has no preset {name!r}; "
                              f"use one of {', '.join(self.presets)}")
        return self.presets[name]

    def make(self, world: World, preset: str, rng: np.random.Generator,
             start: Pose2D | None) -> Node:
        """The node; ``start`` is the true start pose in a trial (None live)."""
        return self.build(world, self.preset(preset), rng, start)

    def live(self, world: World, preset: str, rng: np.random.Generator,
             initial: Pose2D | None) -> Node:
        """The node for a live run, from a given initial estimate (None: unknown)."""
        build = self.build_live or self.build
        return build(world, self.preset(preset), rng, initial)
