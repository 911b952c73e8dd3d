"""The odometry error model delivers the sigmas the README states: 1 %, 5 mm and 5 mrad/sqrt(m)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.sim.odometry import Odometry, OdometryNoise


def test_the_per_trial_scale_error_has_a_one_percent_sigma() -> None:
    scales = np.array([Odometry(OdometryNoise(), np.random.default_rng(seed)).scale
                       for seed in range(3000)])
    # 3000 draws estimate a sigma to about 1.3 %: 10 % is a wide margin, a wrong model is not
    assert (scales - 1.0).std(axis=0) == pytest.approx([0.01] * 3, rel=0.10)
    assert abs((scales - 1.0).mean()) < 0.001


def test_the_random_walk_grows_with_the_square_root_of_the_distance() -> None:
    noise = OdometryNoise(scale_sigma=0.0)
    length_m, step_m = 4.0, 0.02
    ends = []
    for seed in range(500):  # straight ahead, 4 m in 2 cm steps
        odom = Odometry(noise, np.random.default_rng(seed))
        for _ in range(round(length_m / step_m)):
            pose = odom.update(step_m, 0.0, 0.0, 0.02)
        ends.append((pose.x - length_m, pose.yaw))
    along, heading = np.array(ends).T
    # along the path the error is the linear walk alone (documented: 5 mm per sqrt(m));
    # the heading is the angular walk (5 mrad per sqrt(m))
    assert along.std() == pytest.approx(0.005 * math.sqrt(length_m), rel=0.15)
    assert heading.std() == pytest.approx(0.005 * math.sqrt(length_m), rel=0.15)
    assert abs(along.mean()) < 0.002


def test_turning_on_the_spot_drifts_in_heading_only() -> None:
    noise = OdometryNoise(scale_sigma=0.0)
    ends = []
    for seed in range(500):  # two full turns in place, 0.05 rad steps
        odom = Odometry(noise, np.random.default_rng(seed))
        for _ in range(round(4 * math.pi / 0.05)):
            pose = odom.update(0.0, 0.0, 0.05, 0.02)
        ends.append((pose.x, pose.y, pose.yaw))
    x, y, yaw = np.array(ends).T
    assert np.abs(x).max() == 0.0 and np.abs(y).max() == 0.0
    assert yaw.std() == pytest.approx(0.005 * math.sqrt(4 * math.pi), rel=0.15)  # 5 mrad/sqrt(rad)
