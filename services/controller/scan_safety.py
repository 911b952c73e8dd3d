"""The safety layer of the map-following controllers: how far the body can go along its
motion before it meets a scan point the map does not explain, and the speed from which
it still stops short of it. Pure numpy: no simulator, no bus."""

from __future__ import annotations

import math

import numpy as np

from shared.schedule import CONTROL_PERIOD_S


def unmapped(points: np.ndarray, pose, edges, unmapped_m: float) -> np.ndarray:
    """The robot-frame ``(N, 2)`` points farther than ``unmapped_m`` from every mapped
    wall and box edge (``edges``, seen from ``pose``): what the plan did not expect."""
    if not len(points):
        return points
    return points[edges.distance(pose.transform_points(points)) > unmapped_m]


def clear_ahead_m(points: np.ndarray, u: np.ndarray, footprint: np.ndarray, side_m: float,
                  behind_m: float) -> float:
    """How far the body (corners ``footprint``, robot frame) moves along the unit
    robot-frame direction ``u`` before its front meets one of ``points``: the points in
    its swath (``side_m`` wider each side) and no more than ``behind_m`` behind its
    front. Negative when one is already inside; ``inf`` when none is in the way."""
    n = np.array([-u[1], u[0]])
    front, side = float(np.max(footprint @ u)), footprint @ n
    along, across = points @ u - front, points @ n
    hit = (along > -behind_m) & (across > side.min() - side_m) & (across < side.max() + side_m)
    return float(along[hit].min()) if hit.any() else math.inf


def braking_speed(clear_m: float, stop_margin_m: float, speed_mps: float,
                  accel_mps2: float) -> float:
    """The fastest speed from which the base stops ``stop_margin_m`` short of an obstacle
    ``clear_m`` ahead, the scan being up to a period old and the command taking a period
    to act."""
    late_m = 2 * CONTROL_PERIOD_S * speed_mps
    return math.sqrt(2 * accel_mps2 * max(0.0, clear_m - stop_margin_m - late_m))
