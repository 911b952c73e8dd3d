"""Ray-cast LiDAR: ranges match analytic wall distances; defaults see every wall and box."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.lidar.model import LidarConfig, LidarModel
from shared.geometry import Pose2D, points_polygon_distance
from shared.world_loader import load_world

INTERIOR = (-5.0, 5.0, -2.5, 2.5)  # simple world, metres
WALL_HEIGHT_M = 1.0


def analytic_range(origin: np.ndarray, direction: np.ndarray) -> float:
    """Distance along a world-frame ray from inside the box room to its walls."""
    xmin, xmax, ymin, ymax = INTERIOR
    candidates = []
    for axis, lo, hi in ((0, xmin, xmax), (1, ymin, ymax)):
        d = direction[axis]
        if abs(d) > 1e-12:
            candidates.append(((hi if d > 0 else lo) - origin[axis]) / d)
    return min(c for c in candidates if c > 0)


@pytest.mark.parametrize("pose", [Pose2D(0.0, 0.0, 0.0), Pose2D(1.3, -0.7, 0.9),
                                  Pose2D(-3.9, 1.8, -2.6)])
def test_ranges_match_analytic_distances_within_4_sigma(pose: Pose2D) -> None:
    config = LidarConfig()
    with LidarModel(load_world("simple"), config, seed=3) as lidar:
        points = lidar.scan(pose).astype(float)
    mount = np.array([config.mount_x_m, 0.0, config.mount_z_m])
    rel = points - mount
    measured = np.linalg.norm(rel, axis=1)
    direction = rel / measured[:, None]
    yaw = pose.yaw
    rot = np.array([[math.cos(yaw), -math.sin(yaw), 0], [math.sin(yaw), math.cos(yaw), 0],
                    [0, 0, 1]])
    origin = np.array([pose.x, pose.y, 0.0]) + rot @ mount
    world_dirs = direction @ rot.T
    expected = np.array([analytic_range(origin, d) for d in world_dirs])
    # the noise is along the ray, so direction stays exact up to float32 rounding
    err = np.abs(measured - expected)
    assert err.max() <= 4 * config.noise_sigma_m + 1e-3
    assert 0.3 * config.noise_sigma_m < err.std() < 2 * config.noise_sigma_m
    # the horizontal layer sees a wall in every direction
    horizontal = np.abs(rel[:, 2]) < 0.05 * measured
    assert horizontal.sum() == config.horizontal_samples
    # nothing reported above the walls or from the floor
    assert points[:, 2].max() <= WALL_HEIGHT_M + 4 * config.noise_sigma_m
    assert points[:, 2].min() >= config.min_point_z_m


def test_noise_free_scan_is_exact_and_in_robot_frame() -> None:
    config = LidarConfig(noise_sigma_m=0.0, layers=1, elevation_min_rad=0.0,
                         elevation_max_rad=0.0, horizontal_samples=4)
    with LidarModel(load_world("simple"), config) as lidar:
        points = lidar.scan(Pose2D(1.0, 0.5, math.pi / 2))  # facing world +y
    rel = points[:, 0] - config.mount_x_m
    by_azimuth = {round(math.degrees(math.atan2(p[1], r))): p for p, r in zip(points, rel,
                                                                            strict=True)}
    # sensor at world (1.0, 0.6): ahead (world +y) the wall is 1.9 m away, left (world -x) 6 m
    assert by_azimuth[0][0] == pytest.approx(2.0, abs=1e-4)
    assert by_azimuth[90][1] == pytest.approx(6.0, abs=1e-4)
    assert by_azimuth[-180][0] == pytest.approx(-3.0, abs=1e-4)  # 3.1 m behind the sensor
    assert np.allclose(points[:, 2], config.mount_z_m)


@pytest.mark.parametrize("world_name", ["simple", "box1", "box2", "two_rooms"])
def test_default_sensor_sees_every_wall_and_box(world_name: str) -> None:
    world = load_world(world_name)
    pose = world.start.pose
    with LidarModel(world, seed=1) as lidar:
        points = lidar.scan(pose).astype(float)
    xy = pose.transform_points(points[:, :2])
    if world_name == "two_rooms":  # from room A only room A's walls are in sight
        visible = [w for w in world.walls if w.name.startswith("a_") or "shared" in w.name]
    else:
        visible = list(world.walls)
    for wall in visible:
        d = np.min([np.min(np.linalg.norm(xy - c, axis=1)) for c in _samples(wall)])
        assert d < 0.2, f"{world_name}: no LiDAR point near {wall.name}"
    for box in world.boxes if world_name != "two_rooms" else []:
        near = points_polygon_distance(xy, box.footprint()) < 0.05
        assert near.sum() >= 3, f"{world_name}: box {box.name} not seen"


def _samples(wall) -> list[np.ndarray]:
    a, b = np.array(wall.start), np.array(wall.end)
    return [a + s * (b - a) for s in np.linspace(0.1, 0.9, 5)]


def test_dropout_and_seeded_noise() -> None:
    world = load_world("simple")
    pose = Pose2D(0.5, 0.2, 0.1)
    with LidarModel(world, seed=9) as a, LidarModel(world, seed=9) as b, \
            LidarModel(world, seed=10) as c:
        sa, sb, sc = a.scan(pose), b.scan(pose), c.scan(pose)
    assert np.array_equal(sa, sb) and not np.array_equal(sa, sc)
    with LidarModel(world, LidarConfig(dropout_prob=0.5), seed=9) as d:
        kept = len(d.scan(pose))
    assert 0.4 * len(sa) < kept < 0.6 * len(sa)


def test_config_is_validated() -> None:
    with pytest.raises(ValueError, match="range_min_m"):
        LidarConfig(range_min_m=5.0, range_max_m=1.0)
    with pytest.raises(ValueError, match="16000"):
        LidarConfig(layers=100, horizontal_samples=1000)
