"""Boustrophedon lanes over the reachable floor: the geometry a planned sweep follows.

The omnidirectional base keeps one heading (the first room's long axis) and moves
sideways between lanes, so the body is the same rectangle everywhere. Where its centre
may be is the rooms minus every wall and box grown by that rectangle (an exact Minkowski
sum of convex shapes) and a small margin; lanes are lines one body width apart, less an
overlap, cut by that free space. Pure geometry on ``shapely``: no simulator, no bus.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely
from shapely import affinity
from shapely.geometry import LineString, MultiPoint, Point, Polygon

from shared.config import check_numbers
from shared.geometry import Pose2D
from shared.robot import RobotConfig
from shared.world import World


@dataclass(frozen=True)
class LaneConfig:
    """How lanes are laid."""

    overlap_m: float = 0.04   # neighbouring lanes sweep this much of the floor twice
    margin_m: float = 0.04    # clearance kept between the body and every wall and box
    min_lane_m: float = 0.05  # shorter pieces of lane are dropped
    spur_m: float = 0.3       # half the width below which a strip is a spur, not a room

    def __post_init__(self) -> None:
        check_numbers(self)


def lane_heading(world: World) -> float:
    """The heading kept while sweeping: along the first room's longer side."""
    room = world.rooms[0]
    return room.yaw_rad + (0.0 if room.size_m[0] >= room.size_m[1] else math.pi / 2)


def body(robot: RobotConfig, heading: float) -> np.ndarray:
    """The footprint's corners relative to the robot centre at ``heading``."""
    return robot.footprint(Pose2D(0.0, 0.0, heading))


def centre_space(world: World, robot: RobotConfig, heading: float, start: Pose2D,
                 config: LaneConfig) -> Polygon:
    """Where the robot centre can be at ``heading``, in the floor it can reach from
    ``start`` (walls and boxes grown by the body and the margin)."""
    footprint = body(robot, heading)
    grown = [MultiPoint([tuple(o - b) for o in np.asarray(poly) for b in footprint])
             .convex_hull.buffer(config.margin_m, join_style="mitre")
             for _, poly in world.obstacles()]
    rooms = [Polygon(room.footprint()) for room in world.rooms]
    inside = shapely.union_all(rooms).envelope.buffer(1.0, join_style="mitre")
    free = inside.difference(shapely.union_all(grown))
    here = Point(start.x, start.y)
    return min(getattr(free, "geoms", [free]), key=lambda part: part.distance(here))


def free_space(world: World, robot: RobotConfig, heading: float, start: Pose2D,
               config: LaneConfig) -> list[Polygon]:
    """:func:`centre_space` in pieces: one per room and one per doorway between rooms."""
    reached = centre_space(world, robot, heading, start, config)
    rooms = [Polygon(room.footprint()) for room in world.rooms]
    parts = [reached.intersection(room) for room in rooms]
    parts.append(reached.difference(shapely.union_all(rooms)))
    # a room's piece less its narrow spurs (into a doorway): lanes spread over the room's
    # own extent; each spur is a piece of its own
    cores = []
    for part in parts:
        core = part.buffer(-config.spur_m, join_style="mitre").buffer(config.spur_m,
                                                                      join_style="mitre")
        cores += [core, part.difference(core)]
    return [g for part in cores for g in getattr(part, "geoms", [part])
            if isinstance(g, Polygon) and g.area > 1e-4]


def lanes(free: list[Polygon], heading: float, spacing_m: float,
          config: LaneConfig) -> list[LineString]:
    """Lines along ``heading`` across each piece of ``free``, at most ``spacing_m`` apart
    and spread evenly from one side of the piece to the other, cut by it."""
    out: list[LineString] = []
    for piece in free:
        flat = affinity.rotate(piece, -heading, origin=(0, 0), use_radians=True)
        x0, y0, x1, y1 = flat.bounds
        count = max(1, math.ceil((y1 - y0) / spacing_m) + 1)
        for y in np.linspace(y0 + 1e-6, y1 - 1e-6, count):
            cut = LineString([(x0 - 1.0, y), (x1 + 1.0, y)]).intersection(flat)
            for part in getattr(cut, "geoms", [cut]):
                if isinstance(part, LineString) and part.length >= config.min_lane_m:
                    out.append(affinity.rotate(part, heading, origin=(0, 0),
                                               use_radians=True))
    return out


def swept(segments: list[LineString], robot: RobotConfig, heading: float) -> Polygon:
    """The floor the body sweeps along every segment (at the constant heading)."""
    footprint = body(robot, heading)
    shapes = [MultiPoint([(x + bx, y + by) for x, y in seg.coords for bx, by in footprint])
              .convex_hull for seg in segments]
    return shapely.union_all(shapes)


def plan_lanes(world: World, start: Pose2D, robot: RobotConfig | None = None,
               config: LaneConfig | None = None) -> tuple[float, list[LineString]]:
    """The sweep's heading and its lanes for ``world``, from ``start``."""
    robot, config = robot or RobotConfig(), config or LaneConfig()
    heading = lane_heading(world)
    free = free_space(world, robot, heading, start, config)
    return heading, lanes(free, heading, robot.width_m - config.overlap_m, config)
