"""The OmniRobot's body: dimensions, mass, motor strength and its footprint.

Pure geometry, shared by the simulator and the coverage evaluator.
"""

from __future__ import annotations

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
    body_offset_x_m: float = 0.041
    ground_clearance_m: float = 0.02
    mass_kg: float = 22.0
    motor_force_n: float = 2000.0
    motor_torque_nm: float = 500.0

    def __post_init__(self) -> None:
        check_numbers(self, nonnegative=(), unchecked=("body_offset_x_m",))

    def footprint(self, pose: Pose2D) -> np.ndarray:
        """World-frame corners ``(4, 2)`` of the body at ``pose``."""
        center = pose.transform_points(np.array([[self.body_offset_x_m, 0.0]]))[0]
        return rectangle_corners(tuple(center), (self.length_m, self.width_m), pose.yaw)
