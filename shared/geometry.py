"""Planar geometry: SE(2) poses, angle wrapping and oriented rectangles.

Radians throughout, REP-103 frames (x forward, y left, yaw counter-clockwise).
Point arrays are shaped ``(N, 2)`` (or ``(N, 3)`` where z rides along untouched).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def wrap_angle(angle_rad: float) -> float:
    """Wrap an angle into [-pi, pi)."""
    wrapped = (angle_rad + math.pi) % (2.0 * math.pi) - math.pi
    return -math.pi if wrapped >= math.pi else wrapped


def wrap_angles(angles_rad: np.ndarray) -> np.ndarray:
    """:func:`wrap_angle` element by element (the same arithmetic, so the same numbers)."""
    wrapped = (angles_rad + math.pi) % (2.0 * math.pi) - math.pi
    return np.where(wrapped >= math.pi, -math.pi, wrapped)


def rotation_matrix(yaw_rad: float) -> np.ndarray:
    """2x2 rotation taking frame-local vectors to the parent frame."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s], [s, c]])


@dataclass(frozen=True)
class Pose2D:
    """A rigid transform in the plane: the pose of a child frame in its parent."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0

    @classmethod
    def identity(cls) -> Pose2D:
        return cls()

    @classmethod
    def from_xyt(cls, xyt: tuple[float, float, float] | np.ndarray) -> Pose2D:
        x, y, yaw = (float(v) for v in xyt)
        return cls(x, y, wrap_angle(yaw))

    def to_xyt(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)

    def compose(self, other: Pose2D) -> Pose2D:
        """``self * other``: ``other`` expressed in this pose's parent frame."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose2D(self.x + c * other.x - s * other.y,
                      self.y + s * other.x + c * other.y,
                      wrap_angle(self.yaw + other.yaw))

    def inverse(self) -> Pose2D:
        """The transform that undoes this one: ``p.compose(p.inverse()) == identity``."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, wrap_angle(-self.yaw))

    def transform_points(self, points: np.ndarray) -> np.ndarray:
        """Map child-frame points ``(N, 2+)`` into the parent frame (extra columns kept)."""
        pts = np.asarray(points, dtype=float)
        out = pts.copy()
        out[:, :2] = pts[:, :2] @ rotation_matrix(self.yaw).T + (self.x, self.y)
        return out

    def distance_to(self, other: Pose2D) -> float:
        return math.hypot(self.x - other.x, self.y - other.y)


def rectangle_corners(center: tuple[float, float], size: tuple[float, float],
                      yaw_rad: float = 0.0) -> np.ndarray:
    """The four corners ``(4, 2)`` of a rectangle, counter-clockwise."""
    hx, hy = size[0] / 2.0, size[1] / 2.0
    local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
    return local @ rotation_matrix(yaw_rad).T + np.asarray(center, dtype=float)


def _axes(poly: np.ndarray) -> np.ndarray:
    edges = np.roll(poly, -1, axis=0) - poly
    normals = np.stack([-edges[:, 1], edges[:, 0]], axis=1)
    return normals / np.linalg.norm(normals, axis=1, keepdims=True)


def convex_overlap_depth(a: np.ndarray, b: np.ndarray) -> float:
    """Penetration depth of two convex polygons by separating axes; <= 0 when apart."""
    depth = math.inf
    for axis in np.vstack([_axes(a), _axes(b)]):
        pa, pb = a @ axis, b @ axis
        depth = min(depth, min(pa.max(), pb.max()) - max(pa.min(), pb.min()))
    return depth


def counter_clockwise(poly: np.ndarray) -> np.ndarray:
    """The polygon's vertices in counter-clockwise order."""
    nxt = np.concatenate([poly[1:], poly[:1]])
    area2 = float(np.sum(poly[:, 0] * nxt[:, 1] - poly[:, 1] * nxt[:, 0]))
    return poly if area2 >= 0 else poly[::-1]


def points_in_convex_polygon(x: np.ndarray, y: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Boolean mask (shape of ``x``) of points inside or on a convex polygon."""
    a = counter_clockwise(np.asarray(poly, dtype=float))
    edge = np.concatenate([a[1:], a[:1]]) - a
    px, py = np.ravel(x)[None, :], np.ravel(y)[None, :]
    cross = edge[:, :1] * (py - a[:, 1:]) - edge[:, 1:] * (px - a[:, :1])
    return np.all(cross >= -1e-12, axis=0).reshape(np.shape(x))


def points_polygon_distance(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance from each of ``(N, 2)`` points to a counter-clockwise convex polygon (0 inside)."""
    return points_polygons_distance(points, poly[None])[0]


def points_polygons_distance(points: np.ndarray, polys: np.ndarray) -> np.ndarray:
    """``(M, N)`` distances from ``(N, 2)`` points to ``M`` counter-clockwise convex polygons
    of ``K`` vertices each, ``(M, K, 2)``, all at once (0 inside)."""
    a = polys[:, None, :, :]                                   # (M, 1, K, 2)
    ab = np.roll(polys, -1, axis=1)[:, None, :, :] - a
    ap = points[None, :, None, :] - a                          # (M, N, K, 2)
    cross = ab[..., 0] * ap[..., 1] - ab[..., 1] * ap[..., 0]
    inside = np.all(cross >= 0.0, axis=2)
    s = np.clip(np.sum(ap * ab, axis=3) / np.sum(ab * ab, axis=3), 0.0, 1.0)
    nearest = a + s[..., None] * ab
    dist = np.min(np.linalg.norm(points[None, :, None, :] - nearest, axis=3), axis=2)
    return np.where(inside, 0.0, dist)
