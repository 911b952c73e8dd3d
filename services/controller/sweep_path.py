"""The ``plan`` controller's path: lanes in a short tour joined by exact routed
transfers, and the same path laid again around obstacles the map did not have."""

from __future__ import annotations

import math

import numpy as np
import shapely
from shapely.geometry import LineString, MultiPoint, Polygon

from services.controller.lanes import narrow_parts, polygons
from services.controller.transfers import RoutePlanner, nearest_free
from shared import messages as m
from shared.geometry import Pose2D

Point2 = tuple[float, float]
Path = list[tuple[Point2, bool]]  # (waypoint, reached along a lane)
SAME_POINT_M = 1e-6


def tour(dist: np.ndarray, count: int) -> list[tuple[int, bool]]:
    """An order of ``count`` lanes, each ``(lane, reversed)``, with short transfers.

    ``dist`` holds route lengths between the start (row 0) and the lanes' ends (lane
    ``k`` runs from point ``1 + 2k`` to ``2 + 2k``). Nearest end first, then 2-opt:
    reversing a run of lanes (and each lane's direction) while that shortens the tour.
    """
    def entry(k: int, flip: bool) -> int:
        return 2 + 2 * k if flip else 1 + 2 * k

    def leave(k: int, flip: bool) -> int:
        return 1 + 2 * k if flip else 2 + 2 * k

    left, at, order = set(range(count)), 0, []
    while left:
        k, flip = min(((k, f) for k in sorted(left) for f in (False, True)),
                      key=lambda c: dist[at, entry(*c)])
        order.append((k, flip))
        left.discard(k)
        at = leave(k, flip)
    better = True
    while better:
        better = False
        for i in range(len(order)):
            before = leave(*order[i - 1]) if i else 0
            for j in range(i, len(order)):
                after = entry(*order[j + 1]) if j + 1 < len(order) else None
                old = dist[before, entry(*order[i])] + \
                    (dist[leave(*order[j]), after] if after is not None else 0.0)
                new = dist[before, leave(*order[j])] + \
                    (dist[entry(*order[i]), after] if after is not None else 0.0)
                if new < old - 1e-9:
                    order[i:j + 1] = [(k, not f) for k, f in reversed(order[i:j + 1])]
                    better = True
    return order


def lay(free: Polygon, lanes: list[LineString], at: Point2, clearance_m: float,
        narrow: Polygon | None = None) -> tuple[Path, float]:
    """The sweep's path from ``at`` over ``lanes`` inside ``free`` (transfers along the
    middle of ``narrow`` passages), and the length of lane no route reaches (m)."""
    at = nearest_free(free, at)
    router = RoutePlanner(free, clearance_m, narrow)
    ends = [(tuple(map(float, seg.coords[0])), tuple(map(float, seg.coords[-1])))
            for seg in lanes]
    dist = router.distances([at, *(q for pair in ends for q in pair)])
    reach = [k for k in range(len(ends)) if np.isfinite(dist[0, 1 + 2 * k])]
    lost = sum(math.dist(*ends[k]) for k in range(len(ends)) if k not in reach)
    keep = np.concatenate([[0], *([1 + 2 * k, 2 + 2 * k] for k in reach)]).astype(int)
    path: Path = [(at, False)]
    for k, flip in tour(dist[np.ix_(keep, keep)], len(reach)):
        a, b = ends[reach[k]][::-1] if flip else ends[reach[k]]
        hop = router.route(path[-1][0], a)
        if hop is None:  # cannot happen inside one region; left out if it does
            lost += math.dist(a, b)
            continue
        for q in hop[1:]:
            if math.dist(q, path[-1][0]) > SAME_POINT_M:
                path.append((q, False))
        path.append((b, True))
    return path, lost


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
           clearance_m: float, min_lane_m: float,
           narrow_m: float) -> tuple[Polygon, Path, float]:
    """The free space less ``obstacle``, the path over what is left of the lanes, and
    the lane length given up (m)."""
    parts = polygons(free.difference(obstacle))
    if not parts:  # what was seen covers all the free space: nothing is left to sweep
        left = lanes_left(path, k, here)
        return free, [(here, False)], sum(lane.length for lane in left)
    # the part the robot is in (or nearest to)
    smaller = min(parts, key=lambda g: g.distance(shapely.Point(here)))
    kept, before = [], 0.0
    for lane in lanes_left(path, k, here):
        before += lane.length
        cut = lane.intersection(smaller)
        kept += [g for g in getattr(cut, "geoms", [cut])
                 if isinstance(g, LineString) and g.length >= min_lane_m]
    path, unrouted = lay(smaller, kept, here, clearance_m, narrow_parts(smaller, narrow_m))
    return smaller, path, before - sum(g.length for g in kept) + unrouted


def path_markers(path: Path, k: int, pose: Pose2D, target: Point2 | None) -> m.ControllerMarkers:
    """The lanes still to sweep from waypoint ``k`` (up to 40) and the current target,
    in the frame of the robot at ``pose``."""
    ends = [(path[i - 1][0], path[i][0]) for i in range(max(k, 1), len(path)) if path[i][1]][:40]
    to_robot = pose.inverse()
    flat = np.array([q for pair in ends for q in pair], float).reshape(-1, 2)
    local = to_robot.transform_points(flat) if len(flat) else np.zeros((0, 2))
    segs = np.column_stack([local, np.zeros(len(local))]).astype(np.float32)
    none = np.zeros((0, 3), np.float32)
    if target is None:
        return m.ControllerMarkers(t=0.0, points=none, labels="", segments=segs,
                                   image_boxes=none)
    aim = to_robot.transform_points(np.array([target], float))[0]
    return m.ControllerMarkers(t=0.0, points=np.array([[aim[0], aim[1], 0.0]], np.float32),
                               labels="target", segments=segs, image_boxes=none)
