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

NEXT = [1, 2, 3, 0]  # each corner's successor


def edge_normals(polys: np.ndarray) -> np.ndarray:
    """Unit normals ``(K, 4, 2)`` of every edge of ``(K, 4, 2)`` polygons."""
    edges = polys[:, NEXT] - polys
    normals = np.empty_like(edges)
    normals[..., 0], normals[..., 1] = -edges[..., 1], edges[..., 0]
    return normals / np.sqrt(normals[..., 0] ** 2 + normals[..., 1] ** 2)[..., None]


def _projections(body: np.ndarray, obstacles: np.ndarray, normals: np.ndarray | None):
    """The body's and each obstacle's extent on every candidate axis of the pair:
    axes ``(K, 8, 2)`` and the intervals ``(K, 8)`` of each (``normals``: the obstacles'
    edge normals, if known)."""
    axes, *extents = _projections_many(body[None], obstacles[None],
                                       None if normals is None else normals[None])
    return axes[0], *(e[0] for e in extents)


def _projections_many(bodies: np.ndarray, obstacles: np.ndarray, normals: np.ndarray | None):
    """:func:`_projections` for ``M`` bodies ``(M, 4, 2)``, each against its own
    obstacles ``(M, K, 4, 2)``: axes ``(M, K, 8, 2)``, intervals ``(M, K, 8)``."""
    m, k = obstacles.shape[:2]
    axes = np.empty((m, k, 8, 2))
    axes[:, :, :4] = edge_normals(bodies)[:, None]
    axes[:, :, 4:] = edge_normals(obstacles.reshape(-1, 4, 2)).reshape(m, k, 4, 2) \
        if normals is None else normals
    ax, ay = axes[..., 0, None], axes[..., 1, None]                   # (M, K, 8, 1)
    on_body = ax * bodies[:, None, None, :, 0] + ay * bodies[:, None, None, :, 1]
    on_obstacle = ax * obstacles[:, :, None, :, 0] + ay * obstacles[:, :, None, :, 1]
    return (axes, on_body.min(axis=3), on_body.max(axis=3), on_obstacle.min(axis=3),
            on_obstacle.max(axis=3))


def separation(body: np.ndarray, obstacles: np.ndarray, normals: np.ndarray | None = None
               ) -> np.ndarray:
    """Per obstacle, the widest gap between the two on any axis: > 0 apart (a lower bound
    of their distance), <= 0 overlapping (minus the penetration depth)."""
    if not len(obstacles):
        return np.empty(0)
    if normals is None:
        normals = edge_normals(obstacles)
    return separations(body[None], obstacles[None], normals[None])[0]


def separations(bodies: np.ndarray, obstacles: np.ndarray, normals: np.ndarray
                ) -> np.ndarray:
    """:func:`separation` of ``M`` bodies ``(M, 4, 2)``, each from its own obstacles
    ``(M, K, 4, 2)`` with their normals: ``(M, K)``."""
    _, amin, amax, bmin, bmax = _projections_many(bodies, obstacles, normals)
    return np.max(np.maximum(bmin - amax, amin - bmax), axis=2)


def way_out(body: np.ndarray, obstacles: np.ndarray, normals: np.ndarray | None = None
            ) -> tuple[float, tuple[float, float]] | None:
    """The shortest move out of the obstacle the body is deepest in (its depth and unit
    direction), or None when it overlaps none."""
    if not len(obstacles):
        return None
    axes, amin, amax, bmin, bmax = _projections(body, obstacles, normals)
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


def first_contact(body: np.ndarray, obstacles: np.ndarray, move: np.ndarray,
                  normals: np.ndarray | None = None) -> Impact | None:
    """Where translating ``body`` by ``move`` first touches an obstacle, or None if it
    never does within the move. Obstacles the body already overlaps do not stop it, so
    a body that starts inside one can always leave."""
    if not len(obstacles):
        return None
    axes, amin, amax, bmin, bmax = _projections(body, obstacles, normals)
    speed = axes[..., 0] * move[0] + axes[..., 1] * move[1]     # (K, 8)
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
