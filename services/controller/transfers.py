"""Routes between lanes through the robot centre's free space, exact and straight where
they can be.

The shortest path inside a polygon runs straight between its reflex corners (the
corners that jut into the free space), so :class:`RoutePlanner` joins every pair of
reflex corners that see each other (a visibility graph), adds the two ends and takes the
shortest path with ``scipy.sparse.csgraph``. There is no grid: a passage exists
exactly when the polygon has one. Hops are checked against the free space itself; a
second graph over the corners of the free space shrunk by a clearance gives routes
that keep further from walls where that costs little.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import MultiPolygon, Point, Polygon
from shapely.ops import nearest_points

Point2 = tuple[float, float]
SEE_M = 1e-6        # a hop may graze the free space's edge by this much
ROOMY_RATIO = 1.2   # a route with more room is taken if at most this much longer


def reflex_corners(free: Polygon | MultiPolygon) -> np.ndarray:
    """The corners of ``free`` (outlines and holes) where its inside angle exceeds 180
    degrees: the only places a shortest path can bend. ``(n, 2)``."""
    out = []
    rings = [(k, ring) for g in getattr(free, "geoms", [free])
             for k, ring in enumerate([g.exterior, *g.interiors])]
    for k, ring in rings:
        # a corner repeated (as buffers leave them) has no turn at any of its copies
        pts = np.asarray(shapely.remove_repeated_points(ring, 1e-7).coords)[:-1]
        if len(pts) < 3:
            continue
        a, b = pts - np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0) - pts
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        # a counter-clockwise ring has its own inside on the left; the free space is
        # inside the outline and outside each hole
        ccw = shapely.LinearRing(pts).is_ccw
        left = cross > 1e-12 if ccw else cross < -1e-12
        right = cross < -1e-12 if ccw else cross > 1e-12
        out.append(pts[right if k == 0 else left])
    return np.concatenate(out) if out else np.zeros((0, 2))


class VisibilityGraph:
    """Shortest paths between any two points of one free polygon."""

    def __init__(self, free: Polygon, nodes: np.ndarray) -> None:
        self.inside = free.buffer(SEE_M, join_style="mitre")
        shapely.prepare(self.inside)
        self.nodes = nodes[shapely.contains_xy(self.inside, nodes[:, 0], nodes[:, 1])] \
            if len(nodes) else nodes
        n = len(self.nodes)
        rows, cols = np.triu_indices(n, 1)
        seen = self.sees(self.nodes[rows], self.nodes[cols])
        rows, cols = rows[seen], cols[seen]
        length = np.linalg.norm(self.nodes[rows] - self.nodes[cols], axis=1)
        graph = csr_matrix((np.maximum(length, 1e-12), (rows, cols)), shape=(n, n))
        self.dist, self.pred = dijkstra(graph, directed=False, return_predecessors=True) \
            if n else (np.zeros((0, 0)), np.zeros((0, 0), int))

    def sees(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Whether each straight hop ``a[i] -> b[i]`` stays inside the free space."""
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        if not len(a):
            return np.zeros(0, bool)
        same = np.all(np.abs(a - b) < 1e-12, axis=1)
        lines = shapely.linestrings(np.stack([a, b], axis=1))
        lines[same] = shapely.points(a[same])
        return shapely.covers(self.inside, lines)

    def _ends(self, p: Point2) -> tuple[np.ndarray, np.ndarray]:
        """The nodes ``p`` sees and how far each is."""
        if not len(self.nodes):
            return np.zeros(0, int), np.zeros(0)
        near = np.flatnonzero(self.sees(np.tile(p, (len(self.nodes), 1)), self.nodes))
        return near, np.linalg.norm(self.nodes[near] - np.asarray(p), axis=1)

    def distances(self, points: list[Point2]) -> np.ndarray:
        """Route lengths between every pair of ``points`` (``inf`` where there is none)."""
        pts = np.asarray(points, float).reshape(-1, 2)
        k = len(pts)
        ii, jj = np.triu_indices(k, 1)
        out = np.full((k, k), math.inf)
        np.fill_diagonal(out, 0.0)
        direct = self.sees(pts[ii], pts[jj])
        out[ii[direct], jj[direct]] = np.linalg.norm(pts[ii[direct]] - pts[jj[direct]], axis=1)
        if len(self.nodes):
            seen = self.sees(np.repeat(pts, len(self.nodes), axis=0),
                             np.tile(self.nodes, (k, 1))).reshape(k, -1)
            hop = np.where(seen, np.linalg.norm(pts[:, None] - self.nodes[None], axis=2),
                           math.inf)                                   # (k, n)
            for i in range(k):
                via = np.min(hop[i][:, None] + self.dist, axis=0)  # points[i] -> each node
                out[i] = np.minimum(out[i], np.min(via[None] + hop, axis=1))
        out = np.minimum(out, out.T)
        return out

    def route(self, a: Point2, b: Point2) -> tuple[list[Point2], float] | None:
        """The shortest route from ``a`` to ``b`` and its length, or ``None``."""
        if self.sees(np.asarray([a]), np.asarray([b]))[0]:
            return [a, b], math.dist(a, b)
        sa, da = self._ends(a)
        sb, db = self._ends(b)
        if not len(sa) or not len(sb):
            return None
        total = da[:, None] + self.dist[np.ix_(sa, sb)] + db[None, :]
        i, j = np.unravel_index(int(np.argmin(total)), total.shape)
        if not math.isfinite(total[i, j]):
            return None
        chain, node = [int(sb[j])], int(sb[j])
        while node != int(sa[i]):
            node = int(self.pred[int(sa[i]), node])
            chain.append(node)
        middle = [tuple(map(float, self.nodes[c])) for c in reversed(chain)]
        return [a, *middle, b], float(total[i, j])


def centre_line(part: Polygon) -> tuple[Point2, Point2] | None:
    """The middle line of a long, narrow ``part`` (along its least rotated
    rectangle's long side), or ``None`` if it is not at least twice as long as wide."""
    rect = np.asarray(shapely.oriented_envelope(part).exterior.coords)[:4]
    if len(rect) < 4:
        return None
    sides = [np.linalg.norm(rect[1] - rect[0]), np.linalg.norm(rect[2] - rect[1])]
    if max(sides) < 2 * min(sides):
        return None
    if sides[0] >= sides[1]:   # long side 0-1: the middle line joins the short sides' mids
        a, b = (rect[0] + rect[3]) / 2, (rect[1] + rect[2]) / 2
    else:
        a, b = (rect[0] + rect[1]) / 2, (rect[2] + rect[3]) / 2
    return (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))


class RoutePlanner:
    """Routes inside one free region: the exact shortest path, or one that keeps
    ``clearance_m`` more room at its corners when that is at most 20 % longer. With
    ``narrow`` (the passages too narrow to pass off-centre), a hop through one of them
    runs along its middle where that stays free."""

    def __init__(self, free: Polygon, clearance_m: float = 0.0,
                 narrow: Polygon | MultiPolygon | None = None) -> None:
        self.free = free
        self.lines = [(line, g) for g in getattr(narrow, "geoms", [narrow] if narrow else [])
                      if isinstance(g, Polygon) and (line := centre_line(g)) is not None]
        self.exact = VisibilityGraph(free, reflex_corners(free))
        roomy = free.buffer(-clearance_m, join_style="mitre") if clearance_m > 0 else None
        corners = [reflex_corners(g) for g in getattr(roomy, "geoms", [roomy])
                   if isinstance(g, Polygon) and not g.is_empty] if roomy is not None else []
        self.roomy = VisibilityGraph(free, np.concatenate(corners)) if corners else None

    def clear(self, a: Point2, b: Point2) -> bool:
        return bool(self.exact.sees(np.asarray([a]), np.asarray([b]))[0])

    def route(self, a: Point2, b: Point2) -> list[Point2] | None:
        """Waypoints from ``a`` to ``b`` (both included), every hop inside the free
        space, or ``None`` where ``b`` cannot be reached from ``a``."""
        exact = self.exact.route(a, b)
        if exact is None or self.roomy is None or len(exact[0]) == 2:
            return None if exact is None else self._centred(exact[0])
        roomy = self.roomy.route(a, b)
        return self._centred(roomy[0] if roomy is not None and roomy[1] <= ROOMY_RATIO
                             * exact[1] else exact[0])

    def _centred(self, route: list[Point2]) -> list[Point2]:
        """``route`` with each hop that runs through a narrow passage (for at least half
        its middle line's length) taken along that line instead, where every new hop is
        free."""
        out = [route[0]]
        for q in route[1:]:
            p = out[-1]
            hop = shapely.LineString([p, q]) if math.dist(p, q) > 1e-9 else None
            for (c1, c2), part in self.lines:
                if hop is None or hop.intersection(part).length < 0.5 * math.dist(c1, c2):
                    continue
                u = np.subtract(q, p)
                c1, c2 = sorted((c1, c2), key=lambda c: float(np.dot(np.subtract(c, p), u)))
                if self.exact.sees(np.asarray([p, c1, c2]), np.asarray([c1, c2, q])).all():
                    out += [c1, c2]
                    break
            out.append(q)
        return out

    def distances(self, points: list[Point2]) -> np.ndarray:
        """Exact route lengths between every pair of ``points``."""
        return self.exact.distances(points)


def nearest_free(free: Polygon, p: Point2) -> Point2:
    """``p`` if inside ``free``, else the closest point of it."""
    if free.covers(Point(p)):
        return p
    q = nearest_points(free, Point(p))[0]
    return (q.x, q.y)
