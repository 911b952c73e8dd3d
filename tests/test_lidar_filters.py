"""The original LiDAR preprocessing: range cap, closest point per bin, isolation filter."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from shared.lidar_filters import (
    BIN16_MIN_RAD,
    METRICS,
    azimuth,
    closest_per_bin,
    isolation_filter,
    preprocess,
    range_cap,
    ranges,
)


def pts(*xyz) -> np.ndarray:
    return np.array(xyz, dtype=np.float32).reshape(-1, 3)


def test_range_cap_uses_planar_distance() -> None:
    cloud = pts((11.9, 0, 5.0), (12.1, 0, 0), (0, -3, 0))
    np.testing.assert_array_equal(range_cap(cloud, 12.0), pts((11.9, 0, 5.0), (0, -3, 0)))


def test_closest_per_bin_keeps_nearest_and_sorts_by_azimuth() -> None:
    near = (1.0, 0.001, 0.2)     # azimuth 0.001 rad -> bin 0
    far = (3.0, 0.006, 0.2)      # azimuth 0.002 rad -> bin 0
    left = (0.0, 2.0, 0.2)       # pi/2
    right = (0.0, -2.0, 0.2)     # -pi/2
    out = closest_per_bin(pts(far, left, near, right), bin_rad=0.01)
    np.testing.assert_array_equal(out, pts(right, near, left))
    assert np.all(np.diff(azimuth(out)) > 0)


def test_closest_per_bin_caps_at_one_point_per_bin() -> None:
    a = np.linspace(-math.pi, math.pi, 5000, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    out = closest_per_bin(ring, 0.01)
    assert len(out) == len(np.unique(np.floor(a / 0.01)))
    assert len(out) <= 630  # floor(-pi/0.01) .. floor(pi/0.01)


@given(st.lists(st.tuples(st.sampled_from([-2.0, -0.5, 0.0, 0.5, 1.0, 2.0]) | st.floats(-9, 9),
                          st.sampled_from([-1.0, 0.0, 1.0]) | st.floats(-9, 9),
                          st.floats(0, 1)), max_size=120),
       st.sampled_from([0.01, 0.1, 1.0, BIN16_MIN_RAD * 1.01, BIN16_MIN_RAD / 2, 1e-5]),
       st.sampled_from(sorted(METRICS)))
def test_closest_per_bin_is_the_lexsort_of_bin_then_range(points, bin_rad: float,
                                                         metric: str) -> None:
    # the definition: sort by bin, ties by range, ties by input order; first of each bin
    # (the sampled coordinates make equal ranges and shared bins common)
    cloud = np.array(points, dtype=float).reshape(-1, 3)
    bins = np.floor(azimuth(cloud) / bin_rad).astype(np.int64)
    order = np.lexsort((METRICS[metric](cloud), bins))
    first = np.ones(len(order), dtype=bool)
    first[1:] = bins[order][1:] != bins[order][:-1]
    expected = cloud[order[first]]
    np.testing.assert_array_equal(closest_per_bin(cloud, bin_rad, metric), expected)


def test_isolation_filter_examples() -> None:
    lone = (5.0, 5.0, 0.0)
    pair = [(1.0, 0.0, 0.0), (1.15, 0.0, 0.9)]          # 0.15 m apart in x-y, z ignored
    apart = [(-1.0, 0.0, 0.0), (-1.25, 0.0, 0.0)]        # 0.25 m apart
    out = isolation_filter(pts(lone, *pair, *apart), radius_m=0.2)
    np.testing.assert_array_equal(out, pts(*pair))
    assert len(isolation_filter(pts(lone), 0.2)) == 0


@given(st.lists(st.tuples(st.floats(-3, 3), st.floats(-3, 3), st.floats(0, 1)),
                max_size=80), st.floats(0.05, 1.0))
def test_isolation_filter_matches_brute_force(points, radius: float) -> None:
    cloud = np.array(points, dtype=float).reshape(-1, 3)
    d = np.hypot(cloud[:, None, 0] - cloud[None, :, 0], cloud[:, None, 1] - cloud[None, :, 1])
    np.fill_diagonal(d, np.inf)
    expected = cloud[(d <= radius).any(axis=1)] if len(cloud) else cloud
    np.testing.assert_array_equal(isolation_filter(cloud, radius), expected)


def test_preprocess_drops_a_speck_but_keeps_a_wall() -> None:
    a = np.linspace(-0.5, 0.5, 200)
    wall = np.stack([np.full_like(a, 2.0), 2.0 * np.tan(a), np.zeros_like(a)], axis=1)
    speck = np.array([[0.0, -4.0, 0.0]])
    out = preprocess(np.vstack([wall, speck]))
    assert len(out) > 90 and not np.any(np.isclose(out[:, 1], -4.0))
    assert ranges(out).min() >= 2.0 - 1e-9
