"""The world as the page draws it: footprints as polygons, world frame, metres."""

from __future__ import annotations

import numpy as np

from shared.geometry import rectangle_corners
from shared.robot import RobotConfig
from shared.world import World


def _poly(corners: np.ndarray) -> list[list[float]]:
    return [[round(float(x), 4), round(float(y), 4)] for x, y in np.asarray(corners)[:, :2]]


def floor_polygons(world: World) -> list[list[list[float]]]:
    """The floor: each room's interior and each door's opening (through the thickest
    wall), counter-clockwise, so that the page can clip to their union.

    The page clips the swept floor and the tiles to it: the original's tiles lie half a
    tile toward -x and -y, 0.25 m into and past the west and south walls.
    """
    depth = 2.0 * max((w.thickness_m for w in world.walls), default=0.0)
    doors = [rectangle_corners(d.center, (d.width_m, depth), d.yaw_rad) for d in world.doors]
    return [_poly(corners) for corners in [*(r.footprint() for r in world.rooms), *doors]]


def world_json(world: World, robot: RobotConfig | None = None) -> dict:
    """Walls, boxes, patches, doors, rooms and floor of ``world``, and the robot's size."""
    robot = robot or RobotConfig()
    walls = [_poly(w.footprint()) for w in world.walls]
    boxes = [_poly(b.footprint()) for b in world.boxes]
    patches = [{"name": p.name, "rgb": [round(c, 3) for c in p.rgb],
                "centre": list(p.center[:2]), "width_m": p.size_m[0], "yaw": p.yaw_rad}
               for p in world.patches]
    doors = [{"name": d.name, "centre": list(d.center), "width_m": d.width_m, "yaw": d.yaw_rad}
             for d in world.doors]
    rooms = [{"name": r.name, "polygon": _poly(r.footprint())} for r in world.rooms]
    every = np.array([p for group in (walls, boxes) for poly in group for p in poly]
                     or [[-1.0, -1.0], [1.0, 1.0]])
    return {"name": world.name, "walls": walls, "boxes": boxes, "patches": patches,
            "doors": doors, "rooms": rooms, "floor": floor_polygons(world),
            "bounds": [*every.min(axis=0).round(3).tolist(), *every.max(axis=0).round(3).tolist()],
            "robot": {"length_m": robot.length_m, "width_m": robot.width_m,
                      "body_offset_x_m": robot.body_offset_x_m}}
