"""The ``plan`` controller's path: lanes in nearest-end order joined by routed transfers,
and the same path laid again around obstacles the map did not have."""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, Polygon

from services.controller.transfers import Router, nearest_free

Point2 = tuple[float, float]
Path = list[tuple[Point2, bool]]  # (waypoint, reached along a lane)


def transfer_router(free: Polygon, clearance_m: float) -> Router:
    """A router in ``free`` less ``clearance_m`` (transfers cut corners, lanes do not),
    or in ``free`` itself where so much would be lost that the router could not pass."""
    roomy = free.buffer(-clearance_m, join_style="mitre")
    return Router(roomy if roomy.area > 0.5 * free.area else free)


def ordered(todo: list[tuple[Point2, ...]], at: Point2, router: Router) -> Path:
    """Every lane, nearest end first from ``at``, with the transfer to it routed."""
    todo = list(todo)
    path: Path = [(at, False)]
    while todo:
        k, flip = min(((i, f) for i in range(len(todo)) for f in (0, 1)),
                      key=lambda c: math.dist(at, todo[c[0]][-1 if c[1] else 0]))
        a, b = (todo[k][-1], todo[k][0]) if flip else (todo[k][0], todo[k][-1])
        del todo[k]
        path += [(q, False) for q in router.route(at, a)[1:]]
        path.append((b, True))
        at = b
    return path


def lay(free: Polygon, lanes: list[LineString], at: Point2, clearance_m: float) -> Path:
    """The sweep's path from ``at`` over ``lanes`` inside ``free``."""
    todo = [tuple(map(tuple, seg.coords)) for seg in lanes]
    return ordered(todo, nearest_free(free, at), transfer_router(free, clearance_m))


def grown(points: np.ndarray, footprint: np.ndarray, margin_m: float) -> Polygon:
    """Where the robot centre (at the footprint's heading) would touch one of ``points``:
    the body, reflected, around each point, and the margin."""
    shapes = [MultiPoint([tuple(p - b) for b in footprint]).convex_hull for p in points]
    return shapely.union_all(shapes).buffer(margin_m, join_style="mitre")


def lanes_left(path: Path, k: int, here: Point2) -> list[LineString]:
    """The lanes still to sweep from waypoint ``k``: the rest of the one being swept
    (from ``here``) and every later one."""
    out = []
    for i in range(max(k, 1), len(path)):
        if path[i][1]:
            start = here if i == k else path[i - 1][0]
            if math.dist(start, path[i][0]) > 1e-6:
                out.append(LineString([start, path[i][0]]))
    return out


def detour(free: Polygon, path: Path, k: int, here: Point2, obstacle: Polygon,
           clearance_m: float, min_lane_m: float) -> tuple[Polygon, Path, float]:
    """The free space less ``obstacle``, the path over what is left of the lanes, and
    the lane length given up (m)."""
    smaller = free.difference(obstacle)
    if smaller.geom_type != "Polygon":  # the part the robot is in (or nearest to)
        parts = [g for g in getattr(smaller, "geoms", []) if isinstance(g, Polygon)]
        smaller = min(parts, key=lambda g: g.distance(shapely.Point(here)))
    kept, before = [], 0.0
    for lane in lanes_left(path, k, here):
        before += lane.length
        cut = lane.intersection(smaller)
        kept += [g for g in getattr(cut, "geoms", [cut])
                 if isinstance(g, LineString) and g.length >= min_lane_m]
    lost = before - sum(g.length for g in kept)
    return smaller, lay(smaller, kept, here, clearance_m), lost
