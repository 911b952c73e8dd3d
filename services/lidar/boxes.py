"""Exact ray casting against a world of boxes, vectorised in numpy.

Every solid a world holds (walls and boxes) is a box standing on the floor and
turned about z, so one slab test per box and ray gives the same first hit as
PyBullet's ray test on the scene mesh, with no physics client. Like that mesh, the
faces are two-sided: a ray that starts inside a box hits the face it leaves by.
"""

from __future__ import annotations

import numpy as np

from shared.world import World

FLOOR_HALF_M = 20.0  # the floor is a 40 x 40 m square, as in the PyBullet scene mesh
QUIET = {"divide": "ignore", "invalid": "ignore", "over": "ignore"}  # inf and NaN expected


class BoxCaster:
    """First hits of rays against the walls, the boxes and the floor of one world.

    What depends only on the sensor's height and the rays' elevations (the slabs
    between floor and box tops, the distance to the floor) is worked out once and
    kept while those stay the same, as they do for a LiDAR on a ground robot.
    """

    def __init__(self, world: World, floor: bool = True) -> None:
        solids = [((*w.center, w.height_m / 2), (w.length_m / 2, w.thickness_m / 2,
                                                 w.height_m / 2), w.yaw_rad)
                  for w in world.walls]
        solids += [((*b.center, b.height_m / 2), tuple(v / 2 for v in b.size_m), b.yaw_rad)
                   for b in world.boxes]
        self._center = np.array([c for c, _, _ in solids], dtype=float).reshape(-1, 3)
        self._half = np.array([h for _, h, _ in solids], dtype=float).reshape(-1, 3)
        yaw = np.array([y for _, _, y in solids], dtype=float)
        self._cos, self._sin = np.cos(yaw), np.sin(yaw)
        self.floor = floor
        self._height_key: tuple[float, np.ndarray] | None = None
        self._z_slab = self._floor_t = np.empty(0)

    def cast(self, origin: np.ndarray, dirs: np.ndarray, near_m: float, far_m: float
             ) -> np.ndarray:
        """Distance along each unit ray ``(N, 3)`` from ``origin`` to its first hit in
        ``[near_m, far_m]``, or NaN for a ray that hits nothing there."""
        self._height_terms(float(origin[2]), dirs[:, 2])
        best = np.full(len(dirs), np.inf)
        if len(self._center):
            best = self._boxes(origin, dirs, near_m)
        if self.floor:
            t = self._floor_t
            with np.errstate(**QUIET):
                x, y = origin[0] + t * dirs[:, 0], origin[1] + t * dirs[:, 1]
            on = (t >= near_m) & (np.abs(x) <= FLOOR_HALF_M) & (np.abs(y) <= FLOOR_HALF_M)
            best = np.where(on & (t < best), t, best)
        return np.where(best <= far_m, best, np.nan)

    def _height_terms(self, z: float, dz: np.ndarray) -> None:
        """Each box's z slab along each ray, and each ray's floor distance, for height ``z``."""
        key = self._height_key
        if key is not None and key[0] == z and np.array_equal(key[1], dz):
            return
        self._height_key = (z, dz.copy())
        with np.errstate(**QUIET):
            self._floor_t = np.where(dz < 0, -z / dz, np.inf)
            inv = 1.0 / dz
            o, h = (z - self._center[:, 2])[:, None], self._half[:, 2, None]
            t1, t2 = (-h - o) * inv, (h - o) * inv      # +-inf for a level ray
            # fmin/fmax skip the NaN (0 * inf) of a ray lying exactly in a face's plane
            self._z_slab = (np.fmin(t1, t2), np.fmax(t1, t2))

    def _boxes(self, origin: np.ndarray, dirs: np.ndarray, near_m: float) -> np.ndarray:
        """Nearest box face per ray at or beyond ``near_m`` (inf for none): slab tests in
        every box's own frame, ``(boxes, rays)`` at once."""
        c, s, half = self._cos, self._sin, self._half
        rx, ry = origin[0] - self._center[:, 0], origin[1] - self._center[:, 1]  # (B,)
        local_o = (c * rx + s * ry, c * ry - s * rx)
        dx, dy = dirs[:, 0], dirs[:, 1]
        local_d = (np.multiply.outer(c, dx) + np.multiply.outer(s, dy),
                   np.multiply.outer(c, dy) - np.multiply.outer(s, dx))     # (B, N) each
        t_in, t_out = self._z_slab[0].copy(), self._z_slab[1].copy()
        with np.errstate(**QUIET):
            for axis in range(2):
                inv = 1.0 / local_d[axis]
                o, h = local_o[axis][:, None], half[:, axis, None]
                t1, t2 = (-h - o) * inv, (h - o) * inv
                np.fmax(t_in, np.fmin(t1, t2), out=t_in)
                np.fmin(t_out, np.fmax(t1, t2), out=t_out)
        t = np.where(t_in >= near_m, t_in, t_out)          # from inside: the face it leaves by
        t[(t < near_m) | (t_out < t_in)] = np.inf
        return t.min(axis=0)

    def close(self) -> None:
        """Nothing to release (the PyBullet caster has a client to close)."""
