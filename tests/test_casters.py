"""The numpy box caster against PyBullet's ray test: same rays hit, hits within 1 mm.

PyBullet's triangle test on the scene mesh reports hits up to about half a
millimetre beyond a face's edge (its float32 tolerance), where the exact slab test
sees the ray pass the edge. Those rays are allowed, and only those: the PyBullet
hit must lie within 0.6 mm of a solid's surface, and they must be rare.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.lidar.boxes import BoxCaster
from services.lidar.model import LidarConfig, LidarModel
from shared.seeding import stream
from shared.world import World
from shared.world_loader import load_world

WORLDS = ("simple", "box1", "box2", "two_rooms", "two_rooms_b")
EDGE_TOLERANCE_M = 6e-4


def solids(world: World) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """(centre, half extents, yaw) of every wall and box."""
    out = [(np.array([*w.center, w.height_m / 2]),
            np.array([w.length_m / 2, w.thickness_m / 2, w.height_m / 2]), w.yaw_rad)
           for w in world.walls]
    out += [(np.array([*b.center, b.height_m / 2]), np.array(b.size_m) / 2, b.yaw_rad)
            for b in world.boxes]
    return out


def distance_to_solids(world: World, point: np.ndarray) -> float:
    """How far ``point`` lies outside the nearest wall or box (0 on or inside one)."""
    best = math.inf
    for centre, half, yaw in solids(world):
        c, s = math.cos(yaw), math.sin(yaw)
        rel = point - centre
        local = np.array([c * rel[0] + s * rel[1], -s * rel[0] + c * rel[1], rel[2]])
        best = min(best, float(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0))))
    return best


def rays(model: LidarModel, pose) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.array([pose.x, pose.y, 0.0]) + rot @ model._mount, model._dirs @ rot.T


@pytest.mark.parametrize("name", WORLDS)
def test_both_casters_hit_the_same_rays_within_a_millimetre(name: str) -> None:
    world = load_world(name)
    rng = stream(0, "casters")
    poses = [world.sample_start(rng) for _ in range(150)]
    cfg = LidarConfig()
    grazing = total = 0
    with LidarModel(world, LidarConfig(caster="pybullet")) as mesh, LidarModel(world) as exact:
        for pose in poses:
            origin, dirs = rays(mesh, pose)
            a = mesh.caster.cast(origin, dirs, cfg.range_min_m, cfg.range_max_m)
            b = exact.caster.cast(origin, dirs, cfg.range_min_m, cfg.range_max_m)
            total += len(dirs)
            both = np.isfinite(a) & np.isfinite(b)
            agree = (np.isfinite(a) == np.isfinite(b)) & (~both | (np.abs(a - b) <= 1e-3))
            for i in np.flatnonzero(~agree):
                # PyBullet hit nearer than the exact caster (or where it sees nothing),
                # just past an edge
                assert np.isfinite(a[i]) and not b[i] < a[i], (pose, i, a[i], b[i])
                assert distance_to_solids(world, origin + a[i] * dirs[i]) < EDGE_TOLERANCE_M
                grazing += 1
            hit = np.isfinite(b)
            points = origin + b[hit, None] * dirs[hit]
            on_floor = np.abs(points[:, 2]) < 1e-9
            # every exact hit lies on a solid's face or on the floor
            assert all(distance_to_solids(world, p) < 1e-9 for p in points[~on_floor][::37])
    assert grazing <= 1e-3 * total


def test_a_ray_from_inside_a_box_hits_the_face_it_leaves_by() -> None:
    world = load_world("box1")
    caster = BoxCaster(world, floor=False)
    box = world.boxes[0]
    origin = np.array([*box.center, 0.3])
    dirs = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]])
    dist = caster.cast(origin, dirs, 0.0, 12.0)
    half = box.size_m[0] / 2
    assert dist == pytest.approx([half, half, 0.3], abs=1e-12)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-4.8, 4.8), y=st.floats(-2.3, 2.3), z=st.floats(0.05, 0.95),
       az=st.floats(-math.pi, math.pi), el=st.floats(-1.5, 1.5))
def test_an_unobstructed_ray_inside_the_simple_room_meets_its_walls(x, y, z, az, el) -> None:
    # the simple room: interior x in [-5, 5], y in [-2.5, 2.5], walls 1 m high, and a floor
    direction = np.array([[math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                           math.sin(el)]])
    dist = BoxCaster(load_world("simple")).cast(np.array([x, y, z]), direction, 0.0, 50.0)[0]
    d = direction[0]
    exits = [(wall - p) / v for p, v, lo, hi in ((x, d[0], -5.0, 5.0), (y, d[1], -2.5, 2.5))
             if abs(v) > 1e-9 for wall in ((hi if v > 0 else lo),)]
    expected = min([*exits, -z / d[2] if d[2] < -1e-9 else math.inf])
    point = np.array([x, y, z]) + expected * d
    if point[2] > 1.0:  # over the wall top: it flies on to the outside or nothing
        assert not dist <= expected + 1e-9
    else:
        assert dist == pytest.approx(expected, abs=1e-9)
