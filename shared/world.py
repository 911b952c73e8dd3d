"""World model: walls, boxes, patches, doors, rooms and the start region.

The simulator, the sensors and the evaluators all read the same :class:`World`, so
geometry is defined once. Files are found and parsed by :mod:`shared.world_loader`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.config import ConfigError
from shared.geometry import Pose2D, points_polygons_distance, rectangle_corners

OVERLAP_TOLERANCE_M = 1e-6


class WorldError(ConfigError):
    """A world file that cannot be used; the message says where and how to fix it."""


@dataclass(frozen=True)
class Wall:
    """A straight wall from ``start`` to ``end`` (centre line), standing on the floor."""

    name: str
    start: tuple[float, float]
    end: tuple[float, float]
    thickness_m: float
    height_m: float

    @property
    def center(self) -> tuple[float, float]:
        return ((self.start[0] + self.end[0]) / 2, (self.start[1] + self.end[1]) / 2)

    @property
    def length_m(self) -> float:
        return math.dist(self.start, self.end)

    @property
    def yaw_rad(self) -> float:
        return math.atan2(self.end[1] - self.start[1], self.end[0] - self.start[0])

    def footprint(self) -> np.ndarray:
        return rectangle_corners(self.center, (self.length_m, self.thickness_m), self.yaw_rad)


@dataclass(frozen=True)
class Box:
    """A solid box standing on the floor (an obstacle)."""

    name: str
    center: tuple[float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0

    @property
    def height_m(self) -> float:
        return self.size_m[2]

    def footprint(self) -> np.ndarray:
        return rectangle_corners(self.center, self.size_m[:2], self.yaw_rad)


@dataclass(frozen=True)
class Patch:
    """A coloured panel for the camera, visual only (no collision)."""

    name: str
    rgb: tuple[float, float, float]
    center: tuple[float, float, float]
    size_m: tuple[float, float, float]
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Door:
    """An opening in a wall; ``yaw_rad`` is the direction along the opening."""

    name: str
    center: tuple[float, float]
    width_m: float
    yaw_rad: float = 0.0


@dataclass(frozen=True)
class Room:
    """A nominal room rectangle (interior), as a localiser or evaluator expects it."""

    name: str
    center: tuple[float, float]
    size_m: tuple[float, float]
    yaw_rad: float = 0.0

    def footprint(self) -> np.ndarray:
        return rectangle_corners(self.center, self.size_m, self.yaw_rad)


@dataclass(frozen=True)
class StartRegion:
    """Where trials may start the robot, and the default start pose."""

    region_min: tuple[float, float]
    region_max: tuple[float, float]
    pose: Pose2D
    clearance_m: float = 0.5


@dataclass(frozen=True)
class World:
    """Everything static in a simulated world."""

    name: str
    description: str
    source: Path | None
    walls: tuple[Wall, ...]
    boxes: tuple[Box, ...]
    patches: tuple[Patch, ...]
    doors: tuple[Door, ...]
    rooms: tuple[Room, ...]
    start: StartRegion

    def obstacles(self) -> list[tuple[str, np.ndarray]]:
        """(name, footprint) of everything the robot can hit."""
        return ([(f"walls.{w.name}", w.footprint()) for w in self.walls]
                + [(f"boxes.{b.name}", b.footprint()) for b in self.boxes])

    @functools.cached_property
    def _footprints(self) -> np.ndarray:
        """Every obstacle's footprint, stacked ``(M, 4, 2)``."""
        return np.array([poly for _, poly in self.obstacles()], dtype=float).reshape(-1, 4, 2)

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each ``(N, 2)`` point to the nearest wall or box surface."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if not len(self._footprints):
            return np.full(len(pts), np.inf)
        return np.min(points_polygons_distance(pts, self._footprints), axis=0)

    def sample_start(self, rng: np.random.Generator, max_tries: int = 10_000) -> Pose2D:
        """A uniform random start in the region, ``clearance_m`` from every obstacle."""
        lo, hi = np.asarray(self.start.region_min), np.asarray(self.start.region_max)
        for _ in range(max_tries):
            xy = rng.uniform(lo, hi)
            yaw = rng.uniform(-math.pi, math.pi)
            if self.clearance(xy)[0] >= self.start.clearance_m:
                return Pose2D.from_xyt((xy[0], xy[1], yaw))
        raise WorldError(f"{self.name}: no start pose with {self.start.clearance_m} m "
                         f"clearance found in {max_tries} tries")
