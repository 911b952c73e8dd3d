"""Boustrophedon lanes over the reachable floor: the geometry a planned sweep follows.

The omnidirectional base keeps one heading (the first room's long axis) and moves
sideways between lanes, so the body is the same rectangle everywhere. Where its centre
may be is the rooms minus every wall and box grown by that rectangle (an exact Minkowski
sum of convex shapes) and a small margin, as valid polygons without spikes; lanes are
lines one body width apart, less an overlap, each clipped to its own piece of that free
space, and edge runs fill what the lanes leave beside slanted edges. Regions the start
cannot reach are measured, never laid. Pure geometry on ``shapely``: no simulator, no bus.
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
    edge_gain_m2: float = 0.01  # an edge is run along if that sweeps this much more

    def __post_init__(self) -> None:
        check_numbers(self)


def lane_heading(world: World) -> float:
    """The heading kept while sweeping: along the first room's longer side."""
    room = world.rooms[0]
    return room.yaw_rad + (0.0 if room.size_m[0] >= room.size_m[1] else math.pi / 2)


def body(robot: RobotConfig, heading: float) -> np.ndarray:
    """The footprint's corners relative to the robot centre at ``heading``."""
    return robot.footprint(Pose2D(0.0, 0.0, heading))


OPEN_M = 1e-3  # slivers and spikes thinner than twice this are not free space


def polygons(geom) -> list[Polygon]:
    """The polygons of any shapely result, made valid, with no area-less leftovers."""
    geom = shapely.make_valid(geom)
    return [g for g in getattr(geom, "geoms", [geom])
            if isinstance(g, Polygon) and g.area > 1e-6]


def opened(geom) -> list[Polygon]:
    """``geom`` less its zero-width spikes and hair-thin slivers, as valid polygons."""
    geom = shapely.make_valid(geom)
    clean = geom.buffer(-OPEN_M, join_style="mitre").buffer(OPEN_M, join_style="mitre")
    # a mitred corner may stand out a hair past the original: never more than it
    return [shapely.remove_repeated_points(p, 1e-7)
            for p in polygons(clean.intersection(geom))]


def floors(world: World) -> list[Polygon]:
    """The rooms' floors; rooms that abut (an open plan) make one floor."""
    return polygons(shapely.union_all([Polygon(room.footprint()) for room in world.rooms]))


def centre_spaces(world: World, robot: RobotConfig, heading: float,
                  config: LaneConfig) -> list[Polygon]:
    """Every connected region the robot centre can be in at ``heading``: the floor
    around the rooms less every wall and box grown by the body and the margin."""
    footprint = body(robot, heading)
    grown = [MultiPoint([tuple(o - b) for o in np.asarray(poly) for b in footprint])
             .convex_hull.buffer(config.margin_m, join_style="mitre")
             for _, poly in world.obstacles()]
    floor = shapely.union_all(floors(world))
    inside = floor.envelope.buffer(1.0, join_style="mitre")
    return [p for p in opened(inside.difference(shapely.union_all(grown)))
            if p.intersects(floor)]  # not the outside of the outer walls


def reached_of(parts: list[Polygon], start: Pose2D) -> Polygon:
    """The region ``start`` is in, or the nearest one."""
    here = Point(start.x, start.y)
    return min(parts, key=lambda part: part.distance(here))


def centre_space(world: World, robot: RobotConfig, heading: float, start: Pose2D,
                 config: LaneConfig) -> Polygon:
    """Where the robot centre can be at ``heading`` in the floor reachable from
    ``start``."""
    return reached_of(centre_spaces(world, robot, heading, config), start)


def minkowski(region: Polygon, footprint: np.ndarray) -> Polygon:
    """The floor a body with corners ``footprint`` (relative to its centre, a
    rectangle) covers with its centre anywhere in ``region``: an exact Minkowski sum,
    ``region`` swept along the rectangle's two sides in turn."""
    corner, sides = footprint[0], [footprint[1] - footprint[0], footprint[3] - footprint[0]]
    parts = polygons(affinity.translate(region, *corner))
    for side in sides:
        quads = []
        for ring in (r for g in parts for r in (g.exterior, *g.interiors)):
            pts = np.asarray(ring.coords)
            a, b = pts[:-1], pts[1:]
            quads.append(np.stack([a, b, b + side, a + side, a], axis=1))
        hulls = shapely.polygons(np.concatenate(quads))
        hulls = hulls[shapely.area(hulls) > 1e-12]  # an edge along the side sweeps nothing
        parts = polygons(shapely.union_all([*parts, *(affinity.translate(g, *side)
                                                      for g in parts), *hulls]))
    return shapely.union_all(parts)


def unreachable_m2(world: World, robot: RobotConfig, heading: float, parts: list[Polygon],
                   reached: Polygon) -> float:
    """Floor that a body with its centre in one of ``parts`` other than ``reached`` (the
    start's) would cover, and no body from the start could: what is shut off, in m^2."""
    footprint = body(robot, heading)
    others = [p for p in parts if p is not reached]
    if not others:
        return 0.0
    floor = shapely.union_all(floors(world))
    shut = shapely.union_all([minkowski(p, footprint) for p in others]).intersection(floor)
    return float(shut.difference(minkowski(reached, footprint)).area)


def narrow_parts(free: Polygon, narrow_m: float) -> Polygon:
    """The parts of ``free`` less than ``narrow_m`` across: passages just wide enough
    for the body, and the free space's sharpest corners."""
    half = narrow_m / 2
    return free.difference(free.buffer(-half, join_style="mitre")
                           .buffer(half, join_style="mitre"))


def free_space(world: World, reached: Polygon, config: LaneConfig) -> list[Polygon]:
    """``reached`` (the start's :func:`centre_space`) in pieces: one per floor, one per
    doorway between floors, and the floors' narrow spurs (into a doorway) apart, so each
    floor's lanes spread over its own extent. Every piece is a valid polygon without
    spikes."""
    rooms = floors(world)
    parts = [g for room in rooms for g in opened(reached.intersection(room))]
    parts += opened(reached.difference(shapely.union_all(rooms)))
    pieces = []
    for part in parts:
        core = opened(part.buffer(-config.spur_m, join_style="mitre")
                      .buffer(config.spur_m, join_style="mitre").intersection(part))
        pieces += core + opened(part.difference(shapely.union_all(core))) if core \
            else [part]
    return pieces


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
            cut = shapely.make_valid(cut).intersection(flat)  # never past the piece
            for part in getattr(cut, "geoms", [cut]):
                if isinstance(part, LineString) and part.length >= config.min_lane_m:
                    out.append(affinity.rotate(part, heading, origin=(0, 0),
                                               use_radians=True))
    return out


def edge_runs(pieces: list[Polygon], laid: list[LineString], robot: RobotConfig,
              heading: float, config: LaneConfig) -> list[LineString]:
    """Runs along the pieces' edges where the lanes leave floor unswept: beside a box
    turned to the heading, lanes end in steps and leave a triangle at each."""
    footprint = body(robot, heading)
    covered = swept(laid, robot, heading)
    runs: list[LineString] = []
    for piece in pieces:
        missing = minkowski(piece, footprint).difference(covered)
        missing = shapely.union_all(opened(missing.buffer(-0.005).buffer(0.005)))
        if missing.area < config.edge_gain_m2:
            continue
        shapely.prepare(missing)
        for ring in [piece.exterior, *piece.interiors]:
            pts = np.asarray(ring.coords)
            for a, b in zip(pts[:-1], pts[1:], strict=True):
                if math.dist(a, b) < config.min_lane_m:
                    continue
                strip = MultiPoint([tuple(q + f) for q in (a, b) for f in footprint]).convex_hull
                if strip.intersection(missing).area >= config.edge_gain_m2:
                    runs.append(LineString([a, b]))
    return runs


def swept(segments: list[LineString], robot: RobotConfig, heading: float) -> Polygon:
    """The floor the body sweeps along every segment (at the constant heading)."""
    footprint = body(robot, heading)
    shapes = [MultiPoint([(x + bx, y + by) for x, y in seg.coords for bx, by in footprint])
              .convex_hull for seg in segments]
    return shapely.union_all(shapes)


def plan_lanes(world: World, robot: RobotConfig, heading: float, reached: Polygon,
               config: LaneConfig) -> list[LineString]:
    """Every lane of a sweep along ``heading`` over ``reached`` (the start's centre
    space), and the edge runs that fill what the lanes leave."""
    pieces = free_space(world, reached, config)
    laid = lanes(pieces, heading, robot.width_m - config.overlap_m, config)
    return laid + edge_runs(pieces, laid, robot, heading, config)
