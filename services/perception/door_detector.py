"""Doors in a LiDAR scan (the original ``DoorDetector``): range jumps, then jump pairs a door wide.

Points are taken in azimuth order; where the planar range of two neighbours differs by
more than ``jump_m``, the nearer one is a peak (a door jamb seen edge-on). Peaks closer
than ``nms_radius_m`` to a kept one are dropped, and every pair of peaks whose distance
lies in the width window is a door. Points seen through a door can be filtered out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.config import ConfigError, check_numbers
from shared.lidar_filters import azimuth, planar_ranges


@dataclass(frozen=True)
class DoorConfig:
    """The original task-3 values."""

    jump_m: float = 1.0
    nms_radius_m: float = 0.5
    width_min_m: float = 0.8
    width_max_m: float = 1.2

    def __post_init__(self) -> None:
        check_numbers(self)
        if self.width_min_m >= self.width_max_m:
            raise ConfigError("DoorConfig: width_min_m must be below width_max_m")


@dataclass(frozen=True)
class Door:
    """A door opening between two jamb points, robot frame."""

    p1: np.ndarray
    p2: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return (self.p1 + self.p2) / 2

    @property
    def width_m(self) -> float:
        return float(np.linalg.norm(self.p2 - self.p1))

    def normal_toward(self, point: np.ndarray) -> np.ndarray:
        """Unit normal of the door line, on the side of ``point``."""
        d = (self.p2 - self.p1) / max(self.width_m, 1e-12)
        n = np.array([-d[1], d[0]])
        return n if n @ (np.asarray(point) - self.centre) >= 0 else -n

    def center_before(self, point: np.ndarray, offset_m: float) -> np.ndarray:
        """The point ``offset_m`` in front of the door's centre, on the side of ``point``."""
        return self.centre + offset_m * self.normal_toward(point)


def peaks(points: np.ndarray, config: DoorConfig) -> np.ndarray:
    """``(K, 2)`` jamb candidates: the nearer point of each range jump, thinned."""
    if len(points) < 2:
        return np.zeros((0, 2))
    order = np.argsort(azimuth(points))
    pts = points[order, :2]
    r = planar_ranges(points[order])
    nxt = np.roll(np.arange(len(pts)), -1)
    jump = np.abs(r[nxt] - r) > config.jump_m
    nearer = np.where(r[nxt] < r, nxt, np.arange(len(pts)))[jump]
    kept: list[np.ndarray] = []
    for p in pts[nearer]:
        if all(np.hypot(*(p - k)) >= config.nms_radius_m for k in kept):
            kept.append(p)
    return np.array(kept).reshape(-1, 2)


def _angular_order(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(p1, p2) such that turning counter-clockwise from p1 to p2 is the shorter way."""
    da = math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])
    da = (da + math.pi) % (2 * math.pi) - math.pi
    return (a, b) if da >= 0 else (b, a)


def detect_doors(points: np.ndarray, config: DoorConfig) -> list[Door]:
    """Every door in ``(N, 2+)`` robot-frame points, nearest first."""
    found = peaks(np.asarray(points, dtype=float), config)
    doors = []
    for i in range(len(found)):
        for j in range(i + 1, len(found)):
            width = float(np.linalg.norm(found[i] - found[j]))
            if config.width_min_m < width < config.width_max_m:
                doors.append(Door(*_angular_order(found[i], found[j])))
    return sorted(doors, key=lambda d: float(np.hypot(*d.centre)))


def drop_seen_through(points: np.ndarray, door: Door) -> np.ndarray:
    """Points inside the door's bearing span and at least as far as its centre removed."""
    pts = np.asarray(points, dtype=float)
    a1, a2 = math.atan2(door.p1[1], door.p1[0]), math.atan2(door.p2[1], door.p2[0])
    rel = (azimuth(pts) - a1) % (2 * math.pi)
    inside = rel <= (a2 - a1) % (2 * math.pi)
    beyond = planar_ranges(pts) >= float(np.hypot(*door.centre))
    return pts[~(inside & beyond)]
