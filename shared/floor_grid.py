"""A raster over a world's rooms: cells of side ``cell_m`` <-> world metres, and walls and
boxes filled into it (a cell is filled when its centre lies inside, or on, an obstacle).

The coverage evaluator's floor and the ROS 2 bridge's ``/map`` are both made on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.geometry import counter_clockwise
from shared.world import World


@dataclass(frozen=True)
class FloorGrid:
    """A raster over the world's rooms (plus a margin): cell (row, col) <-> metres."""

    x0_m: float
    y0_m: float
    cell_m: float
    rows: int
    cols: int

    @classmethod
    def around(cls, world: World, cell_m: float, margin_m: float = 0.5) -> FloorGrid:
        corners = np.vstack([room.footprint() for room in world.rooms])
        lo, hi = corners.min(axis=0) - margin_m, corners.max(axis=0) + margin_m
        cols, rows = (int(math.ceil(v)) for v in (hi - lo) / cell_m)
        return cls(float(lo[0]), float(lo[1]), cell_m, rows, cols)

    def zeros(self) -> np.ndarray:
        return np.zeros((self.rows, self.cols), dtype=np.uint8)

    def fill(self, mask: np.ndarray, polygon: np.ndarray) -> None:
        """Set every cell whose centre lies inside (or on) a convex polygon (metres)."""
        window = self.cover(polygon)
        if window is not None:
            mask[window[0]] |= window[1]

    def cover(self, polygon: np.ndarray) -> tuple[tuple[slice, slice], np.ndarray] | None:
        """The cells whose centre lies inside (or on) a convex polygon: a window of the
        grid and the inside mask over it, or None if the polygon misses the grid.

        The edge test of :func:`~shared.geometry.points_in_convex_polygon`, with each
        edge's row and column terms worked out once and crossed by broadcasting.
        """
        poly = counter_clockwise(np.asarray(polygon, dtype=float))
        (xlo, ylo), (xhi, yhi) = poly.min(axis=0).tolist(), poly.max(axis=0).tolist()
        c0 = max(math.floor((xlo - self.x0_m) / self.cell_m - 0.5), 0)
        r0 = max(math.floor((ylo - self.y0_m) / self.cell_m - 0.5), 0)
        c1 = min(math.ceil((xhi - self.x0_m) / self.cell_m - 0.5) + 1, self.cols)
        r1 = min(math.ceil((yhi - self.y0_m) / self.cell_m - 0.5) + 1, self.rows)
        if c0 >= c1 or r0 >= r1:
            return None
        xs = self.x0_m + (np.arange(c0, c1) + 0.5) * self.cell_m
        ys = self.y0_m + (np.arange(r0, r1) + 0.5) * self.cell_m
        edge = np.concatenate([poly[1:], poly[:1]]) - poly  # each vertex to the next
        rows = edge[:, :1] * (ys - poly[:, 1:])          # (edges, rows)
        cols = edge[:, 1:] * (xs - poly[:, :1])          # (edges, cols)
        inside = (rows[:, :, None] - cols[:, None, :] >= -1e-12).all(axis=0)
        return (slice(r0, r1), slice(c0, c1)), inside

    def cell_of(self, x: float, y: float) -> tuple[int, int]:
        return (int((y - self.y0_m) // self.cell_m), int((x - self.x0_m) // self.cell_m))

    def centres(self) -> tuple[np.ndarray, np.ndarray]:
        """World x and y of every cell centre, each shaped (rows, cols)."""
        xs = self.x0_m + (np.arange(self.cols) + 0.5) * self.cell_m
        ys = self.y0_m + (np.arange(self.rows) + 0.5) * self.cell_m
        return np.meshgrid(xs, ys)


def obstacle_mask(world: World, grid: FloorGrid) -> np.ndarray:
    mask = grid.zeros()
    for _, poly in world.obstacles():
        grid.fill(mask, poly)
    return mask
