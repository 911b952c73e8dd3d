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
FLOOR_DEPTH_M = 0.5  # as a box under z = 0 (its thickness changes no hit from above)
QUIET = {"divide": "ignore", "invalid": "ignore", "over": "ignore"}  # inf and NaN expected


class BoxCaster:
    """First hits of rays against the walls, the boxes and the floor of one world.

    The floor is one more box, its top face at z = 0. What depends only on the
    sensor's height and the rays' elevations (the slabs between floor and box tops)
    is worked out once and kept while those stay the same, as they do for a LiDAR
    on a ground robot.
    """

    def __init__(self, world: World, floor: bool = True) -> None:
        solids = [((*w.center, w.height_m / 2), (w.length_m / 2, w.thickness_m / 2,
                                                 w.height_m / 2), w.yaw_rad)
                  for w in world.walls]
        solids += [((*b.center, b.height_m / 2), tuple(v / 2 for v in b.size_m), b.yaw_rad)
                   for b in world.boxes]
        if floor:
            solids.append(((0.0, 0.0, -FLOOR_DEPTH_M / 2),
                           (FLOOR_HALF_M, FLOOR_HALF_M, FLOOR_DEPTH_M / 2), 0.0))
        self._center = np.array([c for c, _, _ in solids], dtype=float).reshape(-1, 3)
        self._half = np.array([h for _, h, _ in solids], dtype=float).reshape(-1, 3)
        yaw = np.array([y for _, _, y in solids], dtype=float)
        self._cos, self._sin = c, s = np.cos(yaw), np.sin(yaw)
        # world (dx, dy) to each box's local x (first rows), then local y (last rows)
        self._to_local = np.concatenate([np.stack([c, s], 1), np.stack([-s, c], 1)])
        self._half_xy = np.concatenate([self._half[:, 0], self._half[:, 1]])[:, None]
        self._height_key: tuple[float, np.ndarray] | None = None
        self._z_slab = (np.empty(0), np.empty(0))

    def cast(self, origin: np.ndarray, dirs: np.ndarray, near_m: float, far_m: float
             ) -> np.ndarray:
        """Distance along each unit ray ``(N, 3)`` from ``origin`` to its first hit in
        ``[near_m, far_m]``, or NaN for a ray that hits nothing there."""
        if not len(self._center):
            return np.full(len(dirs), np.nan)
        self._height_terms(float(origin[2]), dirs[:, 2])
        best = self._boxes(origin, dirs, near_m)
        best[best > far_m] = np.nan
        return best

    def _height_terms(self, z: float, dz: np.ndarray) -> None:
        """Each box's z slab along each ray, for a sensor at height ``z``."""
        key = self._height_key
        if key is not None and key[0] == z and np.array_equal(key[1], dz):
            return
        self._height_key = (z, dz.copy())
        with np.errstate(**QUIET):
            inv = 1.0 / dz
            o, h = (z - self._center[:, 2])[:, None], self._half[:, 2, None]
            t1, t2 = (-h - o) * inv, (h - o) * inv      # +-inf for a level ray
            # fmin/fmax skip the NaN (0 * inf) of a ray lying exactly in a face's plane
            self._z_slab = (np.fmin(t1, t2), np.fmax(t1, t2))

    def _boxes(self, origin: np.ndarray, dirs: np.ndarray, near_m: float) -> np.ndarray:
        """Nearest box face per ray at or beyond ``near_m`` (inf for none): slab tests in
        every box's own frame, ``(boxes, rays)`` at once."""
        n = len(self._center)
        rx, ry = origin[0] - self._center[:, 0], origin[1] - self._center[:, 1]  # (B,)
        c, s = self._cos, self._sin
        local_o = np.concatenate([c * rx + s * ry, c * ry - s * rx])[:, None]  # (2B, 1)
        inv = self._to_local @ dirs[:, :2].T                                    # (2B, N)
        with np.errstate(**QUIET):
            np.reciprocal(inv, out=inv)
            near = (-self._half_xy - local_o) * inv
            far = np.multiply(self._half_xy - local_o, inv, out=inv)
            lo = np.fmin(near, far)
            np.fmax(near, far, out=far)
            t_in = np.fmax(lo[:n], lo[n:], out=lo[:n])     # entry: the latest of the slabs'
            np.fmax(t_in, self._z_slab[0], out=t_in)
            t_out = np.fmin(far[:n], far[n:], out=far[:n])  # exit: the earliest
            np.fmin(t_out, self._z_slab[1], out=t_out)
        miss = t_out < t_in
        np.copyto(t_in, t_out, where=t_in < near_m)        # from inside: the face it leaves by
        miss |= t_in < near_m
        t_in[miss] = np.inf
        return t_in.min(axis=0)

    def close(self) -> None:
        """Nothing to release (the PyBullet caster has a client to close)."""
