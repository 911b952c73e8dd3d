"""The original LiDAR preprocessing as pure functions on ``(N, 3)`` robot-frame points.

Order used by the controllers: :func:`range_cap`, :func:`closest_per_bin`,
:func:`isolation_filter`. Azimuth is ``atan2(y, x)`` (0 ahead, positive to the left).
"""

from __future__ import annotations

import numpy as np


def azimuth(points: np.ndarray) -> np.ndarray:
    """Bearing of each point in the robot frame, in [-pi, pi]."""
    return np.arctan2(points[:, 1], points[:, 0])


def ranges(points: np.ndarray) -> np.ndarray:
    """3-D distance of each point from the robot origin (what the original compared)."""
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    return np.sqrt(x * x + y * y + z * z)  # what np.linalg.norm gives, bit for bit, faster


def planar_ranges(points: np.ndarray) -> np.ndarray:
    """Distance of each point from the robot origin in the x-y plane."""
    return np.hypot(points[:, 0], points[:, 1])


METRICS = {"3d": ranges, "planar": planar_ranges}
BIN16_MIN_RAD = 2 * np.pi / 2**15  # finer bins than this do not all fit in 16 bits


def range_cap(points: np.ndarray, range_max_m: float = 12.0) -> np.ndarray:
    """Keep points whose planar distance is below ``range_max_m``."""
    return points[np.hypot(points[:, 0], points[:, 1]) < range_max_m]


def closest_per_bin(points: np.ndarray, bin_rad: float = 0.01, metric: str = "3d"
                    ) -> np.ndarray:
    """Keep the closest point in each azimuth bin, sorted by azimuth.

    Bins are ``floor(azimuth / bin_rad)``, as the original grouped its
    phi-sorted cloud; at 0.01 rad that is at most 630 points. ``metric`` is
    ``"3d"`` (the original's range) or ``"planar"``.
    """
    if len(points) == 0:
        return points.reshape(0, 3)
    return points[bin_winners(azimuth(points), METRICS[metric](points), bin_rad)]


def bin_winners(bearings: np.ndarray, dist: np.ndarray, bin_rad: float) -> np.ndarray:
    """Index of the nearest point (the first of equals) in each bin of ``floor(bearing /
    bin_rad)``, in bin order: what :func:`closest_per_bin` keeps, from the points'
    bearings and distances."""
    if len(dist) == 0:
        return np.zeros(0, dtype=np.intp)
    # sorted by distance, then stably by bin: np.lexsort((dist, bin)) exactly, but with
    # the bins as 16-bit integers numpy sorts them by radix, in linear time
    order = np.argsort(dist, kind="stable")
    bins = np.floor(bearings[order] / bin_rad)
    bins = bins.astype(np.int16 if bin_rad > BIN16_MIN_RAD else np.int64)
    by_bin = np.argsort(bins, kind="stable")
    order, sorted_bins = order[by_bin], bins[by_bin]
    first = np.empty(len(order), dtype=bool)
    first[0] = True
    np.not_equal(sorted_bins[1:], sorted_bins[:-1], out=first[1:])
    return order[first]


def isolation_filter(points: np.ndarray, radius_m: float = 0.2) -> np.ndarray:
    """Keep a point only if another point lies within ``radius_m`` of it in x-y.

    Exact, and cheap on a scan: a point whose neighbour in the array is that close
    is kept at once; only the rest (on a sorted scan, the few isolated ones) are
    compared with every point.
    """
    if len(points) < 2:
        return points[:0]
    x, y = points[:, 0].astype(float), points[:, 1].astype(float)
    r2 = radius_m * radius_m
    keep = adjacent_close(x, y, r2)
    rest = np.flatnonzero(~keep)
    if len(rest):
        keep[rest] = has_neighbour(x, y, rest, r2)
    return points[keep]


def adjacent_close(x: np.ndarray, y: np.ndarray, r2: float) -> np.ndarray:
    """Whether the point before or after each one in the array lies within ``sqrt(r2)``
    in x-y: on a scan sorted by azimuth, almost every point the isolation filter keeps."""
    dx, dy = np.diff(x), np.diff(y)
    step = dx * dx + dy * dy <= r2                           # point i and i + 1 are close
    close = np.zeros(len(x), dtype=bool)
    close[:-1] = step
    close[1:] |= step
    return close


def has_neighbour(x: np.ndarray, y: np.ndarray, idx: np.ndarray, r2: float) -> np.ndarray:
    """Whether each point ``idx`` has another point within ``sqrt(r2)`` in x-y (each
    compared with every point)."""
    d2 = (x[idx, None] - x) ** 2 + (y[idx, None] - y) ** 2
    d2[np.arange(len(idx)), idx] = np.inf                    # not itself
    return (d2 <= r2).any(axis=1)


def isolation_filter_kdtree(points: np.ndarray, radius_m: float = 0.2) -> np.ndarray:
    """:func:`isolation_filter` with scipy's k-d tree (the first implementation, kept
    as the reference the tests compare with)."""
    from scipy.spatial import cKDTree

    if len(points) < 2:
        return points[:0]
    pairs = cKDTree(points[:, :2]).query_pairs(radius_m, output_type="ndarray")
    keep = np.zeros(len(points), dtype=bool)
    keep[pairs.ravel()] = True
    return points[keep]


def preprocess(points: np.ndarray, range_max_m: float = 12.0, bin_rad: float = 0.01,
               isolation_radius_m: float = 0.2, metric: str = "3d") -> np.ndarray:
    """The original pipeline: range cap, closest point per bin, isolation filter."""
    binned = closest_per_bin(range_cap(points, range_max_m), bin_rad, metric)
    return isolation_filter(binned, isolation_radius_m)
