"""Room corners: measured ones from pairs of near-perpendicular lines, model ones from the map.

Two acceptance rules for a measured corner (where the original's code and its paper
differ): ``"original"`` keeps the intersection of the extended lines only when it lies
outside at least one of the two segments (Qt's unbounded intersection), ``"paper"``
only when it lies within both segments, each extended by ``segment_margin_m``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.perception.lines import Segment
from shared.config import ConfigError, check_numbers
from shared.geometry import Pose2D
from shared.world import Room

RULES = ("original", "paper")


@dataclass(frozen=True)
class CornerConfig:
    """Corner test settings."""

    perpendicular_tol_rad: float = 0.2
    rule: str = "original"
    segment_margin_m: float = 0.3
    nms_radius_m: float = 0.0  # 0: keep duplicates (the original's task-2 code discarded its NMS)

    def __post_init__(self) -> None:
        check_numbers(self, nonnegative=("nms_radius_m",))
        if self.rule not in RULES:
            raise ConfigError(f"CornerConfig.rule must be one of {RULES}, got {self.rule!r}")


def _intersection(a: Segment, b: Segment) -> tuple[np.ndarray, float, float] | None:
    """Crossing of the two infinite lines and its position along each (None if parallel)."""
    m = np.column_stack([a.direction, -b.direction])
    if abs(np.linalg.det(m)) < 1e-9:
        return None
    ta, tb = np.linalg.solve(m, b.centre - a.centre)
    return a.centre + ta * a.direction, float(ta), float(tb)


def _within(seg: Segment, t: float, margin_m: float) -> bool:
    return seg.t_min - margin_m <= t <= seg.t_max + margin_m


def measured_corners(lines: list[Segment], config: CornerConfig) -> np.ndarray:
    """``(K, 2)`` corners, robot frame, from every near-perpendicular pair of lines."""
    found: list[np.ndarray] = []
    for i, a in enumerate(lines):
        for b in lines[i + 1:]:
            angle = math.acos(min(1.0, abs(float(a.direction @ b.direction))))
            if abs(angle - math.pi / 2) > config.perpendicular_tol_rad:
                continue
            hit = _intersection(a, b)
            if hit is None:
                continue
            point, ta, tb = hit
            inside = _within(a, ta, 0.0) and _within(b, tb, 0.0)
            if config.rule == "original" and inside:
                continue
            if config.rule == "paper" and not (_within(a, ta, config.segment_margin_m)
                                               and _within(b, tb, config.segment_margin_m)):
                continue
            found.append(point)
    corners = np.array(found).reshape(-1, 2)
    return suppress(corners, config.nms_radius_m) if config.nms_radius_m > 0 else corners


def suppress(corners: np.ndarray, radius_m: float) -> np.ndarray:
    """Greedy non-maximum suppression: drop corners within ``radius_m`` of an earlier one."""
    kept: list[np.ndarray] = []
    for c in corners:
        if all(np.hypot(*(c - k)) >= radius_m for k in kept):
            kept.append(c)
    return np.array(kept).reshape(-1, 2)


def room_corners(rooms: tuple[Room, ...]) -> np.ndarray:
    """``(4 R, 2)`` world-frame corners of the map's room rectangles."""
    return np.vstack([room.footprint() for room in rooms])


def to_robot_frame(world_points: np.ndarray, estimate: Pose2D) -> np.ndarray:
    """``R(theta)^T (C - T)``: map points as the robot at ``estimate`` would see them."""
    return estimate.inverse().transform_points(world_points)
