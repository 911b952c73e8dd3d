"""Contacts of a moving convex body with static convex obstacles, by separating axes.

Pure geometry for the kinematic engine (:mod:`services.sim.kinematic`): how far a body
may translate before it first touches an obstacle (the exact time of impact of a
translation, per separating axis), the contact's normal, and how far apart a body and
its obstacles are. Polygons are ``(4, 2)`` arrays of corners in order; obstacles are
stacked ``(K, 4, 2)``. Every obstacle the world has is a rectangle, so four corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def edge_normals(polys: np.ndarray) -> np.ndarray:
    """Unit normals ``(K, 4, 2)`` of every edge of ``(K, 4, 2)`` polygons."""
    edges = np.roll(polys, -1, axis=1) - polys
    normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
    return normals / np.linalg.norm(normals, axis=-1, keepdims=True)


def _projections(body: np.ndarray, obstacles: np.ndarray):
    """The body's and each obstacle's extent on every candidate axis of the pair:
    axes ``(K, 8, 2)`` and the intervals ``(K, 8)`` of each."""
    k = len(obstacles)
    axes = np.concatenate([np.broadcast_to(edge_normals(body[None]), (k, 4, 2)),
                           edge_normals(obstacles)], axis=1)
    on_body = np.einsum("vj,kaj->kav", body, axes)
    on_obstacle = np.einsum("kvj,kaj->kav", obstacles, axes)
    return (axes, on_body.min(axis=2), on_body.max(axis=2), on_obstacle.min(axis=2),
            on_obstacle.max(axis=2))


def separation(body: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Per obstacle, the widest gap between the two on any axis: > 0 apart (a lower bound
    of their distance), <= 0 overlapping (minus the penetration depth)."""
    if not len(obstacles):
        return np.empty(0)
    _, amin, amax, bmin, bmax = _projections(body, obstacles)
    return np.max(np.maximum(bmin - amax, amin - bmax), axis=1)


def way_out(body: np.ndarray, obstacles: np.ndarray) -> tuple[float, tuple[float, float]] | None:
    """The shortest move out of the obstacle the body is deepest in (its depth and unit
    direction), or None when it overlaps none."""
    if not len(obstacles):
        return None
    axes, amin, amax, bmin, bmax = _projections(body, obstacles)
    overlap = np.minimum(amax, bmax) - np.maximum(amin, bmin)  # (K, 8), <= 0: apart there
    shallowest = overlap.min(axis=1)
    inside = shallowest > 0.0
    if not inside.any():
        return None
    k = int(np.argmax(np.where(inside, shallowest, -np.inf)))
    a = int(np.argmin(overlap[k]))
    # out on the side the body's middle is on
    sign = 1.0 if amin[k, a] + amax[k, a] >= bmin[k, a] + bmax[k, a] else -1.0
    return float(overlap[k, a]), (sign * float(axes[k, a, 0]), sign * float(axes[k, a, 1]))


@dataclass(frozen=True)
class Impact:
    """The first contact of a translation: the fraction of it done, and the contact's
    unit normal (pointing from the obstacle to the body)."""

    fraction: float
    normal: tuple[float, float]


def first_contact(body: np.ndarray, obstacles: np.ndarray, move: np.ndarray) -> Impact | None:
    """Where translating ``body`` by ``move`` first touches an obstacle, or None if it
    never does within the move. Obstacles the body already overlaps do not stop it, so
    a body that starts inside one can always leave."""
    if not len(obstacles):
        return None
    axes, amin, amax, bmin, bmax = _projections(body, obstacles)
    speed = axes @ move                                         # (K, 8)
    with np.errstate(divide="ignore", invalid="ignore"):
        toward = np.where(speed > 0, (bmin - amax) / speed, (bmax - amin) / speed)
        away = np.where(speed > 0, (bmax - amin) / speed, (bmin - amax) / speed)
    still = speed == 0.0
    apart = (amax <= bmin) | (amin >= bmax)
    enter = np.where(still, np.where(apart, np.inf, -np.inf), toward)
    leave = np.where(still, np.where(apart, -np.inf, np.inf), away)
    first, last = enter.max(axis=1), leave.min(axis=1)
    hits = (first >= 0.0) & (first <= 1.0) & (first < last)
    if not hits.any():
        return None
    k = int(np.argmin(np.where(hits, first, np.inf)))
    a = int(np.argmax(enter[k]))
    sign = -1.0 if speed[k, a] > 0 else 1.0
    return Impact(float(first[k]), (sign * float(axes[k, a, 0]), sign * float(axes[k, a, 1])))
