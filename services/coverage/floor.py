"""Rasters of the floor for coverage: obstacles, the robot's footprint, reachable floor.

A :class:`FloorGrid` maps world metres to cells of side ``cell_m``. "Reachable free
floor" is every cell some collision-free robot pose covers, over poses whose centre
is connected to the start through collision-free centres (any of ``headings``
orientations), so it excludes obstacles and corners the body cannot enter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from shared.config import ConfigError
from shared.floor_grid import FloorGrid, obstacle_mask
from shared.geometry import Pose2D
from shared.robot import RobotConfig
from shared.world import World

__all__ = ["FloorGrid", "obstacle_mask"]  # with the rasters below


def _footprint_kernel(robot: RobotConfig, yaw: float, cell_m: float, flip: bool
                      ) -> np.ndarray:
    """The footprint at heading ``yaw`` as a kernel centred on the robot origin."""
    corners = robot.footprint(Pose2D(0.0, 0.0, yaw))
    if flip:
        corners = -corners
    half = int(math.ceil(np.abs(corners).max() / cell_m)) + 1
    local = FloorGrid(-(half + 0.5) * cell_m, -(half + 0.5) * cell_m, cell_m,
                      2 * half + 1, 2 * half + 1)
    kernel = local.zeros()
    local.fill(kernel, corners)
    return kernel


@dataclass(frozen=True)
class Reachability:
    """Where the robot centre can be, and which floor its footprint can sweep."""

    centres: np.ndarray   # uint8 mask: reachable robot-centre cells
    floor: np.ndarray     # uint8 mask: reachable free floor cells

    def floor_area_m2(self, grid: FloorGrid) -> float:
        return float(self.floor.sum()) * grid.cell_m ** 2


def reachability(world: World, robot: RobotConfig, grid: FloorGrid, start: Pose2D,
                 headings: int = 16) -> Reachability:
    """Compute reachable centres and sweepable floor from ``start`` (see module doc)."""
    obstacles = obstacle_mask(world, grid)
    yaws = [2.0 * math.pi * k / headings for k in range(headings)]
    free = [1 - cv2.dilate(obstacles, _footprint_kernel(robot, yaw, grid.cell_m, flip=False))
            for yaw in yaws]
    union = np.bitwise_or.reduce(free)
    _, labels = cv2.connectedComponents(union, connectivity=4)
    row, col = grid.cell_of(start.x, start.y)
    inside = 0 <= row < grid.rows and 0 <= col < grid.cols
    label = labels[row, col] if inside else 0
    if label == 0:
        raise ConfigError(f"start ({start.x:.2f}, {start.y:.2f}) is not a free robot pose")
    component = (labels == label).astype(np.uint8)
    floor = grid.zeros()
    for yaw, f in zip(yaws, free, strict=True):
        reach = f & component
        floor |= cv2.dilate(reach, _footprint_kernel(robot, yaw, grid.cell_m, flip=True))
    return Reachability(centres=component, floor=floor & (1 - obstacles))
