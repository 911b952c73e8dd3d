"""The kinematic engine's contacts: the walls and boxes of one or many rooms against the
bodies moving in them, each tick's moves checked together.

A move is checked only once the body has gone as far as the nearest obstacle allowed
(the free distance, kept per room); then, for every room at once, the obstacles within
reach, whether the move's end overlaps one, and whether the body now touches one (a
contact begins). A move that overlaps is cut room by room (:mod:`services.sim.blocking`).
Rooms' obstacles are padded to one count; a padding entry is never near anything. One
room (a :class:`~services.sim.kinematic.KinematicSimulator`) and many (a
:class:`~services.sim.fleet.Fleet`) run the same code, so a room's moves are the same
numbers alone or in a batch.
"""

from __future__ import annotations

import math

import numpy as np

from services.sim.blocking import CONTACT_MARGIN_M, blocked_move, body_corners
from services.sim.contact import NEXT, edge_normals, separations
from shared.geometry import points_polygon_distance
from shared.robot import RobotConfig
from shared.world import World

NEAR_SLACK_M = 0.05  # obstacles this much beyond the tick's reach are checked too
PADDING = np.array([[1.0, 1.0], [0.0, 1.0], [0.0, 0.0], [1.0, 0.0]])  # a unit square


def hypot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``math.hypot`` element by element (numpy's hypot differs in the last bit)."""
    return np.fromiter(map(math.hypot, a.tolist(), b.tolist()), float, len(a))


def bodies(robot: RobotConfig, poses: np.ndarray) -> np.ndarray:
    """:func:`~services.sim.blocking.body_corners` of ``(M, 3)`` poses: ``(M, 4, 2)``, the
    same arithmetic on arrays."""
    if len(poses) == 1:
        return body_corners(robot, *poses[0].tolist())[None]
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    cx, cy = poses[:, 0] + c * robot.body_offset_x_m, poses[:, 1] + s * robot.body_offset_x_m
    hx, hy = robot.length_m / 2.0, robot.width_m / 2.0
    ax, ay, bx, by = hx * c, hx * s, hy * s, hy * c
    out = np.empty((len(poses), 4, 2))
    out[:, 0, 0], out[:, 0, 1] = cx + ax - bx, cy + ay + by
    out[:, 1, 0], out[:, 1, 1] = cx - ax - bx, cy - ay + by
    out[:, 2, 0], out[:, 2, 1] = cx - ax + bx, cy - ay - by
    out[:, 3, 0], out[:, 3, 1] = cx + ax + bx, cy + ay - by
    return out


class Contacts:
    """``n`` rooms' obstacles against their bodies; room i's from :meth:`place`. Keeps per
    room how far the body may go unchecked, whether it touches something, and how many
    contacts have begun."""

    def __init__(self, n: int, robot: RobotConfig) -> None:
        self.n, self.robot = n, robot
        self.reach_m = robot.circumscribed_radius_m
        self.free_m, self.travel_m = np.full(n, -1.0), np.zeros(n)
        self.touching = np.zeros(n, dtype=bool)
        self.count = np.zeros(n, dtype=np.int64)
        self._grow(0)

    def _grow(self, k: int) -> None:
        """Room arrays for ``k`` obstacles each (what is there is kept, the rest padding)."""
        old = getattr(self, "obstacles", np.zeros((self.n, 0, 4, 2)))
        polys = np.broadcast_to(PADDING, (self.n, k, 4, 2)).copy()
        real = np.zeros((self.n, k), dtype=bool)
        if old.shape[1]:
            polys[:, :old.shape[1]], real[:, :old.shape[1]] = old, self.real
        self.obstacles, self.real = polys, real
        self._derive()

    def _derive(self, rows: slice | int = slice(None)) -> None:
        """The edge normals and edges of rooms ``rows`` (all of them: made afresh)."""
        if isinstance(rows, slice):
            shape = self.obstacles.shape
            self.normals, self._edges = np.empty(shape), np.empty(shape)
            self._edge_sq = np.empty(shape[:3])
        polys = self.obstacles[rows]
        self.normals[rows] = edge_normals(polys.reshape(-1, 4, 2)).reshape(polys.shape)
        self._edges[rows] = polys[..., NEXT, :] - polys
        self._edge_sq[rows] = (self._edges[rows] ** 2).sum(axis=-1)

    def place(self, i: int, world: World) -> None:
        """Room i holds ``world``'s walls and boxes, and its body is touching nothing."""
        polys = np.array([poly for _, poly in world.obstacles()], dtype=float).reshape(-1, 4, 2)
        if len(polys) > self.obstacles.shape[1]:
            self._grow(len(polys))
        self.obstacles[i] = PADDING
        self.obstacles[i, :len(polys)] = polys
        self.real[i] = np.arange(self.obstacles.shape[1]) < len(polys)
        self._derive(i)
        self.free_m[i], self.travel_m[i], self.touching[i], self.count[i] = -1.0, 0.0, False, 0

    def resolve(self, idx: np.ndarray, start: np.ndarray, end: np.ndarray):
        """Rooms ``idx``'s moves this tick, from poses ``start`` to ``end`` ``(M, 3)``, as far
        as their worlds let them: (the poses reached, which were cut, where a contact
        began for each or None)."""
        step_m = hypot(end[:, 0] - start[:, 0], end[:, 1] - start[:, 1])
        free = self.travel_m[idx] + step_m < self.free_m[idx]  # nothing within reach
        self.travel_m[idx[free]] += step_m[free]
        self.touching[idx[free]] = False
        pose, cut = end.copy(), np.zeros(len(idx), dtype=bool)
        began: list[tuple[float, float] | None] = [None] * len(idx)
        check = np.flatnonzero(~free)
        if len(check):
            self._check(idx[check], check, start, pose, cut, step_m, began)
        return pose, cut, began

    def _check(self, rooms, rows, start, pose, cut, step_m, began) -> None:
        """The full check of ``rooms`` (rows ``rows`` of the tick's arrays), in place."""
        dist = np.where(self.real[rooms], self._distance(rooms, start[rows]), np.inf)
        self.free_m[rooms] = dist.min(axis=1, initial=np.inf) - self.reach_m - CONTACT_MARGIN_M
        near = dist <= (self.reach_m + step_m[rows] + NEAR_SLACK_M)[:, None]
        obstacles, normals = self.obstacles[rooms], self.normals[rooms]
        gaps = np.where(near, separations(bodies(self.robot, pose[rows]), obstacles, normals),
                        np.inf)
        for j in np.flatnonzero(gaps.min(axis=1, initial=np.inf) <= 0.0).tolist():
            row = rows[j]
            pose[row] = blocked_move(self.robot, tuple(start[row].tolist()),
                                     tuple(pose[row].tolist()),
                                     (obstacles[j][near[j]], normals[j][near[j]]))
            cut[row] = True
        moved = pose[rows]
        self.travel_m[rooms] = hypot(moved[:, 0] - start[rows, 0], moved[:, 1] - start[rows, 1])
        corners = bodies(self.robot, moved)
        gaps = np.where(near, separations(corners, obstacles, normals), np.inf)
        touching = gaps.min(axis=1, initial=np.inf) <= CONTACT_MARGIN_M
        new = touching & ~self.touching[rooms]
        self.touching[rooms] = touching
        for j in np.flatnonzero(new).tolist():
            self.count[rooms[j]] += 1
            obstacle = obstacles[j, int(np.argmin(gaps[j]))]
            corner = corners[j, int(np.argmin(points_polygon_distance(corners[j], obstacle)))]
            began[rows[j]] = (float(corner[0]), float(corner[1]))

    def _distance(self, rooms: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Each point's distance ``(M, K)`` to its room's obstacles (0 inside)."""
        a, ab = self.obstacles[rooms], self._edges[rooms]
        px = points[:, 0, None, None] - a[..., 0]                      # (M, K, 4)
        py = points[:, 1, None, None] - a[..., 1]
        inside = (ab[..., 0] * py - ab[..., 1] * px >= 0.0).all(axis=2)
        t = np.minimum(np.maximum((px * ab[..., 0] + py * ab[..., 1]) / self._edge_sq[rooms],
                                  0.0), 1.0)
        dx, dy = px - t * ab[..., 0], py - t * ab[..., 1]
        return np.where(inside, 0.0, np.sqrt(dx * dx + dy * dy).min(axis=2))
