"""Tracking against the known walls: point-to-line matching from the predicted pose.

While the estimate is good, each scan point is matched to the nearest edge of the map's
walls and boxes and a small least-squares solve moves the pose (a few rounds of
point-to-line ICP): hundreds of constraints for well under a millisecond. The corner
pipeline (lines, corners, Hungarian matching) bootstraps and recovers; a scan that does
not pin the pose down here (too few matches, a poor fit, walls in one direction only)
goes to it as well.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.config import check_numbers
from shared.geometry import Pose2D, wrap_angle
from shared.world import World


@dataclass(frozen=True)
class WallTrackConfig:
    """Rounds, gates and the checks a tracked pose must pass."""

    rounds: int = 3
    thin: int = 3                  # the early rounds use every thin-th point
    gate_first_m: float = 0.3      # a point farther from every edge is not matched
    gate_last_m: float = 0.08      # the gate shrinks to this over the rounds
    min_points: int = 40           # matched points a solve needs
    max_rms_m: float = 0.03        # a worse fit after the last round is refused
    min_constraint: float = 0.05   # weakest translation direction's share of the points

    def __post_init__(self) -> None:
        check_numbers(self)


def map_edges(world: World) -> EdgeMap:
    """Every edge of the world's walls and boxes, each with its outward normal."""
    edges, normals = [], []
    for _, poly in world.obstacles():
        poly = np.asarray(poly, dtype=float)
        turn = 1.0 if _signed_area(poly) > 0 else -1.0  # counter-clockwise: right is out
        for i in range(len(poly)):
            a, b = poly[i], poly[(i + 1) % len(poly)]
            d = (b - a) / max(float(np.linalg.norm(b - a)), 1e-12)
            edges.append((a, b))
            normals.append(turn * np.array([d[1], -d[0]]))
    return EdgeMap(np.asarray(edges), np.asarray(normals))


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@dataclass(frozen=True)
class Tracked:
    """One tracking answer: the pose, whether it passed the checks, and its fit."""

    pose: Pose2D
    ok: bool
    matches: int = 0
    rms_m: float = 0.0
    max_error_m: float = 0.0


class EdgeMap:
    """The map's edges in the form matching needs: origin, direction, outward normal
    (away from the wall or box it bounds), length."""

    def __init__(self, edges: np.ndarray, outward: np.ndarray) -> None:
        self.a = edges[:, 0]
        d = edges[:, 1] - edges[:, 0]
        self.length = np.linalg.norm(d, axis=1)
        self.u = d / np.maximum(self.length, 1e-12)[:, None]
        self.n = outward
        self.a_u = np.einsum("ij,ij->i", self.a, self.u)
        self.a_n = np.einsum("ij,ij->i", self.a, self.n)

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Per point: its distance to the nearest edge (ends included), for telling what
        the map explains from what it does not."""
        along = points @ self.u.T - self.a_u
        across = points @ self.n.T - self.a_n
        beyond = along - np.clip(along, 0.0, self.length)
        return np.sqrt(np.min(across ** 2 + beyond ** 2, axis=1))

    def nearest(self, points: np.ndarray, viewpoint: tuple[float, float]
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per point: its distance to the nearest edge the viewpoint can see (the faces
        turned toward it, so never a wall's far side), the signed distance to that edge's
        line and the edge's index. A point beyond both ends of its edge is left out (its
        line says nothing about it): ``inf``."""
        along = points @ self.u.T - self.a_u            # (N, S)
        across = points @ self.n.T - self.a_n
        beyond = along - np.clip(along, 0.0, self.length)
        dist2 = across ** 2 + beyond ** 2
        facing = np.asarray(viewpoint) @ self.n.T - self.a_n > 0.0
        dist2[:, ~facing] = np.inf
        best = np.argmin(dist2, axis=1)
        rows = np.arange(len(points))
        dist = np.sqrt(dist2[rows, best])
        dist[beyond[rows, best] != 0.0] = np.inf
        return dist, across[rows, best], best


def track(points: np.ndarray, pose: Pose2D, edges: EdgeMap,
          config: WallTrackConfig) -> Tracked:
    """Refine ``pose`` so that the robot-frame ``(N, 2)`` points lie on the map's edges.

    The early rounds use every ``thin``-th point (they only need to get close); the last
    uses all, and its fit is judged on the residuals its own solve leaves (linearised).
    """
    every = np.asarray(points, dtype=float)[:, :2]
    x, y, yaw = pose.x, pose.y, pose.yaw
    for k in range(config.rounds):
        last = k == config.rounds - 1
        pts = every if last else every[::config.thin]
        frac = k / max(1, config.rounds - 1)
        gate = config.gate_first_m + frac * (config.gate_last_m - config.gate_first_m)
        c, s = np.cos(yaw), np.sin(yaw)
        turned = pts @ np.array([[c, s], [-s, c]])                   # R p
        dist, across, best = edges.nearest(turned + (x, y), (x, y))
        keep = dist < gate
        need = config.min_points if last else config.min_points // config.thin
        if keep.sum() < need:
            return Tracked(pose, False, int(keep.sum()))
        n, rp = edges.n[best[keep]], turned[keep]
        jac = np.column_stack([n, n[:, 0] * -rp[:, 1] + n[:, 1] * rp[:, 0]])
        info = jac.T @ jac
        if np.linalg.eigvalsh(info[:2, :2])[0] < config.min_constraint * len(n):
            return Tracked(pose, False, int(len(n)))  # walls in one direction only
        step = np.linalg.solve(info, -jac.T @ across[keep])
        x, y, yaw = x + step[0], y + step[1], wrap_angle(yaw + step[2])
    fit = np.abs(across[keep] + jac @ step)
    rms = float(np.sqrt(np.mean(fit ** 2)))
    return Tracked(Pose2D(x, y, yaw), rms <= config.max_rms_m, int(len(fit)), rms,
                   float(fit.max()))
