"""Routes between lanes through the robot centre's free space: straight where the line
stays inside it, else A* on a grid over it, shortened by line of sight."""

from __future__ import annotations

import heapq
import math

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import nearest_points

Point2 = tuple[float, float]


class Router:
    """Shortest routes inside one free region (the robot centre's, at one heading)."""

    def __init__(self, free: Polygon, cell_m: float = 0.1) -> None:
        self.free, self.cell_m = free, cell_m
        self.inside = free.buffer(1e-6)
        shapely.prepare(self.inside)
        x0, y0, x1, y1 = free.bounds
        self.x0, self.y0 = x0, y0
        self.cols, self.rows = int(math.ceil((x1 - x0) / cell_m)) + 1, \
            int(math.ceil((y1 - y0) / cell_m)) + 1
        xs = x0 + np.arange(self.cols) * cell_m
        ys = y0 + np.arange(self.rows) * cell_m
        gx, gy = np.meshgrid(xs, ys)
        self.ok = shapely.contains_xy(free, gx, gy)  # (rows, cols)

    def clear(self, a: Point2, b: Point2) -> bool:
        return self.inside.contains(LineString([a, b])) if a != b else True

    def _cell(self, p: Point2) -> tuple[int, int]:
        """The free cell nearest ``p``."""
        r = min(max(int(round((p[1] - self.y0) / self.cell_m)), 0), self.rows - 1)
        c = min(max(int(round((p[0] - self.x0) / self.cell_m)), 0), self.cols - 1)
        if self.ok[r, c]:
            return r, c
        rr, cc = np.nonzero(self.ok)
        k = int(np.argmin((rr - r) ** 2 + (cc - c) ** 2))
        return int(rr[k]), int(cc[k])

    def _xy(self, cell: tuple[int, int]) -> Point2:
        return (self.x0 + cell[1] * self.cell_m, self.y0 + cell[0] * self.cell_m)

    def route(self, a: Point2, b: Point2) -> list[Point2]:
        """Waypoints from ``a`` to ``b`` (both included)."""
        if self.clear(a, b):
            return [a, b]
        start, goal = self._cell(a), self._cell(b)
        came: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
        cost = {start: 0.0}
        todo = [(0.0, start)]
        steps = [(dr, dc, math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1)
                 if dr or dc]
        while todo:
            _, cell = heapq.heappop(todo)
            if cell == goal:
                break
            for dr, dc, length in steps:
                nxt = (cell[0] + dr, cell[1] + dc)
                if not (0 <= nxt[0] < self.rows and 0 <= nxt[1] < self.cols) \
                        or not self.ok[nxt]:
                    continue
                new = cost[cell] + length
                if new < cost.get(nxt, math.inf):
                    cost[nxt], came[nxt] = new, cell
                    heapq.heappush(todo, (new + math.hypot(goal[0] - nxt[0],
                                                           goal[1] - nxt[1]), nxt))
        if goal not in came:
            return [a, b]  # no way round: the safety layer will stop short
        cells = [goal]
        while came[cells[-1]] is not None:
            cells.append(came[cells[-1]])
        path = [a, *(self._xy(c) for c in reversed(cells)), b]
        return self._shorten(path)

    def _shorten(self, path: list[Point2]) -> list[Point2]:
        """Drop every waypoint the previous kept one can see past."""
        out, i = [path[0]], 0
        while i < len(path) - 1:
            j = len(path) - 1
            while j > i + 1 and not self.clear(path[i], path[j]):
                j -= 1
            out.append(path[j])
            i = j
        return out


def nearest_free(free: Polygon, p: Point2) -> Point2:
    """``p`` if inside ``free``, else the closest point of it."""
    if free.contains(Point(p)):
        return p
    q = nearest_points(free, Point(p))[0]
    return (q.x, q.y)
