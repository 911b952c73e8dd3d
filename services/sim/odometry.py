"""Wheel odometry model: integrates the robot's true motion with seeded errors.

Per trial, each axis gets a fixed scale error (wheel radius and slip bias); per
step, the increments get white noise whose variance grows with the distance
travelled, so the estimate drifts like a real one and never jumps.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.config import check_numbers
from shared.geometry import Pose2D, wrap_angle

NORMALS_BLOCK = 256  # odometry steps' worth of noise drawn at once


@dataclass(frozen=True)
class OdometryNoise:
    """Error model of the odometry (1-sigma values)."""

    scale_sigma: float = 0.01
    linear_noise_m_per_sqrt_m: float = 0.005
    angular_noise_rad_per_sqrt_m: float = 0.005
    angular_noise_rad_per_sqrt_rad: float = 0.005

    def __post_init__(self) -> None:
        check_numbers(self, nonnegative=("*",))


class Odometry:
    """Dead reckoning from true robot-frame increments, corrupted by the noise model."""

    def __init__(self, noise: OdometryNoise, rng: np.random.Generator) -> None:
        self.noise = noise
        self._rng = rng
        self.scale = 1.0 + noise.scale_sigma * rng.standard_normal(3)
        self._scale = self.scale.tolist()  # plain floats: the same values, cheaper arithmetic
        self.pose = Pose2D.identity()
        self.velocity = (0.0, 0.0, 0.0)
        self._normals: list[float] = []  # drawn in blocks: the same numbers, drawn faster

    def _draw3(self) -> list[float]:
        if not self._normals:
            self._normals = self._rng.standard_normal(3 * NORMALS_BLOCK).tolist()[::-1]
        pop = self._normals.pop
        return [pop(), pop(), pop()]

    def update(self, dx_m: float, dy_m: float, dyaw_rad: float, dt_s: float) -> Pose2D:
        """Add one step's true robot-frame motion; returns the new odom-frame pose."""
        n = self.noise
        dist = math.hypot(dx_m, dy_m)
        e = self._draw3()
        lin_sigma = n.linear_noise_m_per_sqrt_m * math.sqrt(dist)
        ang_sigma = math.hypot(n.angular_noise_rad_per_sqrt_m * math.sqrt(dist),
                               n.angular_noise_rad_per_sqrt_rad * math.sqrt(abs(dyaw_rad)))
        sx, sy, syaw = self._scale
        mx = dx_m * sx + lin_sigma * e[0]
        my = dy_m * sy + lin_sigma * e[1]
        myaw = dyaw_rad * syaw + ang_sigma * e[2]
        # integrate at the mid-heading of the step
        c, s = math.cos(myaw / 2.0), math.sin(myaw / 2.0)
        self.pose = self.pose.compose(Pose2D(c * mx - s * my, s * mx + c * my,
                                             wrap_angle(myaw)))
        if dt_s > 0:
            self.velocity = (mx / dt_s, my / dt_s, myaw / dt_s)
        return self.pose
