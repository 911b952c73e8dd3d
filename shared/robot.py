"""The OmniRobot: its body, the planar velocity it is commanded in, and what the sim reports.

Pure data and geometry, shared by the simulator, the sensors, the evaluators and the
world checks, so the body is defined once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.config import check_numbers
from shared.geometry import Pose2D, rectangle_corners


@dataclass(frozen=True)
class RobotConfig:
    """OmniRobot body (the original Shadow's collision box) and motor strength."""

    length_m: float = 0.46
    width_m: float = 0.44
    height_m: float = 0.71
    body_offset_x_m: float = 0.041  # the box's centre lies this far ahead of the base frame
    ground_clearance_m: float = 0.02
    mass_kg: float = 22.0
    motor_force_n: float = 2000.0
    motor_torque_nm: float = 500.0

    def __post_init__(self) -> None:
        check_numbers(self, nonnegative=(), unchecked=("body_offset_x_m",))

    def footprint(self, pose: Pose2D) -> np.ndarray:
        """World-frame corners ``(4, 2)`` of the body at ``pose``."""
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        center = (pose.x + c * self.body_offset_x_m, pose.y + s * self.body_offset_x_m)
        return rectangle_corners(center, (self.length_m, self.width_m), pose.yaw)

    @property
    def circumscribed_radius_m(self) -> float:
        """Farthest point of the body from the base frame's origin (0.349 m by default)."""
        return math.hypot(abs(self.body_offset_x_m) + self.length_m / 2, self.width_m / 2)


TOP_SPEED_MPS = 1.5  # the base's fastest planar speed (the simulated base clamps to it)

# hand-driving speeds (linear m/s, yaw rad/s) shared by every teleop front end
TELEOP_SLOW = (0.3, 0.8)
TELEOP_FAST = (0.8, 2.0)


@dataclass(frozen=True)
class Twist:
    """A planar velocity in the robot frame."""

    vx: float = 0.0
    vy: float = 0.0
    wz: float = 0.0

    def is_zero(self) -> bool:
        return self.vx == 0.0 and self.vy == 0.0 and self.wz == 0.0


@dataclass(frozen=True)
class RobotState:
    """What one sim tick produced: truth, odometry and a contact that just began."""

    t: float
    pose: Pose2D
    velocity: Twist
    odom_pose: Pose2D
    odom_velocity: Twist
    contact_xy: tuple[float, float] | None
    contacts: int
    driven_by: str = ""  # the base's command source at t ("auto", "teleop"), "" for none
