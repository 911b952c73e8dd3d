"""The closed localisation task's route: each room's centre and a point near each corner.

The task scores arrivals at these points and the ``waypoints`` controller visits
them; both read the route from here, so neither needs the other.
"""

from __future__ import annotations

import numpy as np

from shared.geometry import Pose2D
from shared.world import World

CORNER_INSET_M = 1.0  # how far in from each room corner the route's corner points lie


def corner_tour(world: World, inset_m: float = CORNER_INSET_M) -> list[tuple[float, float]]:
    """Centre, corner 1, centre, corner 2, ... for each room (corners ``inset_m`` in)."""
    out: list[tuple[float, float]] = []
    for room in world.rooms:
        half = np.array(room.size_m) / 2 - inset_m
        c = Pose2D(*room.center, room.yaw_rad)
        for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1)):
            corner = c.transform_points(np.array([[sx * half[0], sy * half[1]]]))[0]
            out += [room.center, (float(corner[0]), float(corner[1]))]
        out.append(room.center)
    return out
