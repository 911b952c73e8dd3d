"""World model and its TOML loader: walls, boxes, patches, doors, rooms, start region.

A world file is validated as it loads; every error names the file, the key and
the fix. The simulator, the LiDAR and later the evaluators all read the same
:class:`World`, so geometry is defined once.
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.geometry import Pose2D, points_polygon_distance, rectangle_corners

REPO_WORLDS = Path(__file__).resolve().parent.parent / "worlds"
OVERLAP_TOLERANCE_M = 1e-6


class WorldError(ValueError):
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

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each ``(N, 2)`` point to the nearest wall or box surface."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        dists = [points_polygon_distance(pts, poly) for _, poly in self.obstacles()]
        return np.min(dists, axis=0) if dists else np.full(len(pts), np.inf)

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


def world_search_path() -> list[Path]:
    """Folders searched for ``<name>.toml``: $ZENCOMP_WORLDS, ./worlds, the checkout's worlds/."""
    dirs = [Path(p) for p in os.environ.get("ZENCOMP_WORLDS", "").split(os.pathsep) if p]
    return [*dirs, Path.cwd() / "worlds", REPO_WORLDS]


def available_worlds() -> list[str]:
    names = {p.stem for d in world_search_path() if d.is_dir() for p in d.glob("*.toml")}
    return sorted(names)


def resolve_world(name_or_path: str | Path) -> Path:
    """Path of a world given as a file path or a bare name such as ``box1``."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.is_file():
        if not path.is_file():
            raise WorldError(f"world file {path} does not exist")
        return path
    for folder in world_search_path():
        candidate = folder / f"{name_or_path}.toml"
        if candidate.is_file():
            return candidate
    known = available_worlds()
    hint = difflib.get_close_matches(str(name_or_path), known, n=1)
    raise WorldError(f"no world named {name_or_path!r}"
                     + (f"; did you mean {hint[0]!r}?" if hint else "")
                     + f" (known: {', '.join(known) or 'none'}; "
                       "set ZENCOMP_WORLDS to add a folder)")


def load_world(name_or_path: str | Path) -> World:
    """Load and validate a world by name or path."""
    path = resolve_world(name_or_path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"{path}: not valid TOML ({exc})") from exc
    from shared.world_schema import parse_world  # the schema imports this module

    return parse_world(data, path)
