"""Wall lines from 2-D LiDAR points: RANSAC extraction and a least-squares refit.

A port of the original's detector: each round samples point pairs among the points
not yet used, keeps the candidate with the most inliers (or the first holding more
than ``early_stop_fraction`` of them), refits it by total least squares (the principal
axis of its inliers) and marks its inliers used. Detection stops at the first line
that is too short or has too few points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.config import ConfigError, check_numbers


@dataclass(frozen=True)
class LineConfig:
    """RANSAC settings (the original's values, in metres)."""

    distance_threshold_m: float = 0.05
    min_points: int = 20
    iterations: int = 100
    max_lines: int = 10
    min_length_m: float = 0.3
    early_stop_fraction: float = 0.8
    refits: int = 1  # 1: the original's one refit; more: re-select inliers and refit again

    def __post_init__(self) -> None:
        check_numbers(self)
        if not 0 < self.early_stop_fraction <= 1 or self.min_points < 2:
            raise ConfigError("LineConfig: early_stop_fraction in (0, 1], min_points >= 2")


@dataclass(frozen=True)
class Segment:
    """A fitted wall line: a point on it, its unit direction, its extent and support."""

    centre: np.ndarray     # (2,) m
    direction: np.ndarray  # (2,) unit vector
    t_min: float           # extent along direction from centre, m
    t_max: float
    inliers: int

    @property
    def normal(self) -> np.ndarray:
        return np.array([-self.direction[1], self.direction[0]])

    @property
    def endpoints(self) -> np.ndarray:
        """(2, 2): the two ends of the segment."""
        return np.vstack([self.centre + self.t_min * self.direction,
                          self.centre + self.t_max * self.direction])

    @property
    def length_m(self) -> float:
        return self.t_max - self.t_min


def fit_line(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Total least squares: (centroid, unit direction) of ``(N, 2)`` points."""
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    return centre, vt[0]


def _segment(points: np.ndarray, centre: np.ndarray, direction: np.ndarray) -> Segment:
    t = (points - centre) @ direction
    return Segment(centre, direction, float(t.min()), float(t.max()), len(points))


def extract_lines(points: np.ndarray, config: LineConfig, rng: np.random.Generator
                  ) -> list[Segment]:
    """Lines in ``(N, 2+)`` robot-frame points, most supported first."""
    pts = np.asarray(points, dtype=float)[:, :2]
    free = np.ones(len(pts), dtype=bool)
    lines: list[Segment] = []
    while len(lines) < config.max_lines and free.sum() >= config.min_points:
        cand = pts[free]
        pairs = rng.integers(0, len(cand), size=(config.iterations, 2))
        a, b = cand[pairs[:, 0]], cand[pairs[:, 1]]
        d = b - a
        norm = np.hypot(d[:, 0], d[:, 1])
        ok = norm > 1e-9
        n = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.where(ok, norm, 1.0)[:, None]
        dist = np.abs((cand[None, :, :] - a[:, None, :]) @ n[..., None])[..., 0]  # (K, N)
        counts = np.where(ok, (dist < config.distance_threshold_m).sum(axis=1), 0)
        early = np.flatnonzero(counts > config.early_stop_fraction * len(cand))
        best = int(early[0]) if len(early) else int(np.argmax(counts))
        inliers = dist[best] < config.distance_threshold_m
        if counts[best] < config.min_points:
            break
        centre, direction = fit_line(cand[inliers])
        for _ in range(config.refits - 1):  # re-select inliers around the refit line
            normal = np.array([-direction[1], direction[0]])
            inliers = np.abs((cand - centre) @ normal) < config.distance_threshold_m
            if inliers.sum() < config.min_points:
                break
            centre, direction = fit_line(cand[inliers])
        segment = _segment(cand[inliers], centre, direction)
        if segment.length_m < config.min_length_m or segment.inliers < config.min_points:
            break
        lines.append(segment)
        idx = np.flatnonzero(free)
        free[idx[inliers]] = False
    return lines
