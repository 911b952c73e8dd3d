"""The kinematic engine's contact model on its own: it stops at surfaces, slides along
them, never penetrates, and moves in free space as the PyBullet engine does."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.sim.contact import first_contact, separation
from services.sim.kinematic import KinematicSimulator
from services.sim.simulator import SimConfig, Simulator
from shared.geometry import (
    Pose2D,
    convex_overlap_depth,
    points_polygon_distance,
    rectangle_corners,
)
from shared.robot import Twist
from shared.world_loader import load_world
from tests.test_sim import drive

TICK_S = 1 / 60


def depth(sim, pose: Pose2D) -> float:
    """How deep the body at ``pose`` is in the worst obstacle (< 0: apart by at least that)."""
    body = sim.config.robot.footprint(pose)
    return max(convex_overlap_depth(body, poly) for _, poly in sim.world.obstacles())


def gap(sim, pose: Pose2D) -> float:
    """Distance from the body at ``pose`` to the nearest obstacle's surface: between convex
    polygons apart, it is from a corner of one of them to the other."""
    body = sim.config.robot.footprint(pose)
    theirs = min(float(np.min(points_polygon_distance(poly, body)))
                 for _, poly in sim.world.obstacles())
    return min(float(sim.world.clearance(body).min()), theirs)


@pytest.mark.parametrize("twist, start", [
    (Twist(1.5, 0.0, 0.0), Pose2D(3.0, 0.0, 0.0)),            # head-on into the east wall
    (Twist(0.0, 1.5, 0.0), Pose2D(0.0, 1.0, 0.0)),            # sideways into the north wall
    (Twist(1.0, 0.0, 0.0), Pose2D(-3.0, -1.5, -2.5)),         # at an angle into a corner
    (Twist(1.2, 0.0, 0.8), Pose2D(4.0, -1.0, 0.0)),           # turning while pushing
])
def test_driving_at_a_wall_stops_at_its_surface_and_never_enters_it(twist, start) -> None:
    with KinematicSimulator(load_world("simple"), start=start) as sim:
        states = drive(sim, twist, 6.0)
    assert max(depth(sim, s.pose) for s in states) < 0.0  # never inside, not even touching
    assert min(gap(sim, s.pose) for s in states) <= 1e-3  # it reached the surface
    if twist.wz == 0.0:  # and, pushing straight on, rests at it within 1 mm
        assert gap(sim, states[-1].pose) <= 1e-3
    assert states[-1].contacts >= 1
    first = next(s for s in states if s.contact_xy is not None)
    assert sim.world.clearance(np.array([first.contact_xy]))[0] < 2e-3


def test_pressed_into_a_wall_it_stays_there_and_counts_the_contact_once() -> None:
    world = load_world("box1")  # box at (3.95, 0.2), 0.6 m
    with KinematicSimulator(world, start=Pose2D(2.0, 0.2, 0.0)) as sim:
        states = drive(sim, Twist(0.8, 0.0, 0.0), 5.0)
    final = states[-1]
    front = final.pose.x + sim.config.robot.body_offset_x_m + sim.config.robot.length_m / 2
    assert 3.95 - 0.3 - 1e-3 <= front < 3.95 - 0.3
    assert final.contacts == 1
    assert final.velocity.vx == pytest.approx(0.0, abs=1e-3)
    resting = [s.pose for s in states[-120:]]
    assert max(abs(p.x - final.pose.x) + abs(p.y - final.pose.y) for p in resting) < 1e-9
    # the odometry integrates the true motion: none while pressed, so it stands still too
    odoms = [s.odom_pose for s in states[-120:]]
    assert max(abs(o.x - odoms[-1].x) + abs(o.y - odoms[-1].y) for o in odoms) < 1e-12


def test_a_body_turning_in_place_at_a_wall_is_pushed_off_it_and_turns() -> None:
    """A rectangle's corners sweep out as it turns: flat against a wall, the turn pushes the
    body away from the wall instead of jamming it there for good. (PyBullet's solver jams
    it: a turn commanded flat against a wall does not turn at all; docs/performance.md.)"""
    with KinematicSimulator(load_world("simple"), start=Pose2D(0.0, 1.0, 0.0)) as sim:
        pressed = drive(sim, Twist(0.0, 1.0, 0.0), 2.0)[-1]
        states = drive(sim, Twist(0.0, 0.0, 2.0), 2.0)
    assert gap(sim, pressed.pose) <= 1e-3
    assert states[-1].pose.yaw - pressed.pose.yaw == pytest.approx(
        math.remainder(2.0 * 2.0 - 0.25, math.tau), abs=0.05)  # 2 rad/s, less its ramp
    assert pressed.pose.y - states[-1].pose.y > 0.01  # pushed off the north wall
    assert max(depth(sim, s.pose) for s in states) < 0.0


def test_driving_diagonally_into_a_wall_slides_along_it() -> None:
    with KinematicSimulator(load_world("simple"), start=Pose2D(-2.0, 1.0, 0.0)) as sim:
        before = drive(sim, Twist(0.0, 1.0, 0.0), 2.0)[-1]  # pressed into the north wall
        after = drive(sim, Twist(0.6, 0.6, 0.0), 2.0)[-1]
    assert after.pose.y == pytest.approx(before.pose.y, abs=1e-3)  # held at the wall
    # along it, at the command's tangential 0.6 m/s (less its 0.3 s ramp)
    assert 0.6 * 2.0 - 0.15 < after.pose.x - before.pose.x <= 0.6 * 2.0
    assert gap(sim, after.pose) <= 1e-3 and depth(sim, after.pose) < 0.0


def test_a_box_turned_30_degrees_stops_the_body_on_its_face_and_it_slides_off(tmp_path) -> None:
    world_file = tmp_path / "turned.toml"
    world_file.write_text(_TURNED_BOX)
    world = load_world(world_file)
    with KinematicSimulator(world, start=Pose2D(-2.0, -0.25, 0.0)) as sim:
        states = drive(sim, Twist(0.8, 0.0, 0.0), 4.0)
    assert max(depth(sim, s.pose) for s in states) < 0.0
    hit = next(i for i, s in enumerate(states) if s.contact_xy is not None)
    # the box's face meets the body's front corner turned 60 degrees away from head-on:
    # pushing straight on, the body slides down the face at 0.433 of its speed
    slid = states[hit].pose.y - states[hit + 30].pose.y
    assert slid == pytest.approx(0.433 * 0.8 * 0.5, rel=0.1)
    assert max(gap(sim, s.pose) for s in states[hit:hit + 30]) <= 1e-3


_TURNED_BOX = """
name = "turned"
description = "one box turned 30 degrees in a room"

[[rooms]]
name = "room"
center = [0.0, 0.0]
size_m = [8.0, 6.0]

[start]
region_min = [-3.5, -2.5]
region_max = [3.5, 2.5]
pose = [-2.0, -0.25, 0.0]
clearance_m = 0.5

[[walls]]
name = "north"
from = [-4.04, 3.04]
to = [4.04, 3.04]
thickness_m = 0.08
height_m = 1.0

[[walls]]
name = "south"
from = [-4.04, -3.04]
to = [4.04, -3.04]
thickness_m = 0.08
height_m = 1.0

[[walls]]
name = "east"
from = [4.04, -3.0]
to = [4.04, 3.0]
thickness_m = 0.08
height_m = 1.0

[[walls]]
name = "west"
from = [-4.04, -3.0]
to = [-4.04, 3.0]
thickness_m = 0.08
height_m = 1.0

[[boxes]]
name = "turned"
center = [0.5, 0.0]
size_m = [0.8, 0.8, 0.6]
yaw_rad = 0.5235987755982988
"""


def test_free_motion_is_the_pybullet_engine_s_within_a_millimetre() -> None:
    """Away from obstacles both engines move the body as the base's setpoint says."""
    world, start = load_world("simple"), Pose2D(-1.0, -0.5, 0.3)
    moves = [Twist(0.8, 0.2, 0.5), Twist(-0.3, 0.6, -1.0), Twist(0.0, 0.0, 2.0)]
    with Simulator(world, SimConfig(physics_hz=120), start=start) as physics, \
            KinematicSimulator(world, SimConfig(physics_hz=120), start=start) as kinematic:
        for twist in moves:
            a, b = drive(physics, twist, 1.0)[-1], drive(kinematic, twist, 1.0)[-1]
            assert math.hypot(a.pose.x - b.pose.x, a.pose.y - b.pose.y) < 1e-3
            assert abs(math.remainder(a.pose.yaw - b.pose.yaw, math.tau)) < 1e-3
            assert b.velocity.vx == pytest.approx(a.velocity.vx, abs=1e-2)


def test_the_same_seed_gives_the_same_states_bit_for_bit() -> None:
    def run() -> list:
        with KinematicSimulator(load_world("box2"), seed=7, start=Pose2D(0.0, 0.0, 0.4)) as sim:
            return [*drive(sim, Twist(1.2, 0.3, 0.6), 4.0), *drive(sim, Twist(-1.0, 0.8, -2.0),
                                                                    4.0)]
    assert run() == run()


def test_limits_hold_as_on_the_base() -> None:
    with KinematicSimulator(load_world("simple"), start=Pose2D(-4.0, 0.0, 0.0)) as sim:
        states = drive(sim, Twist(3.0, 0.0, 0.0), 2.0)
    vx = np.array([0.0] + [s.velocity.vx for s in states])
    assert np.max(np.diff(vx)) <= 2.0 * TICK_S * 1.0001 and vx.max() <= 1.5 + 1e-12
    assert vx[15] == pytest.approx(0.5, abs=0.01)


def test_first_contact_of_a_square_moving_at_another() -> None:
    square = rectangle_corners((0.0, 0.0), (1.0, 1.0))
    wall = rectangle_corners((3.0, 0.0), (1.0, 4.0))[None]
    impact = first_contact(square, wall, np.array([4.0, 0.0]))  # faces 2 m apart
    assert impact.fraction == pytest.approx(0.5) and impact.normal == pytest.approx((-1, 0))
    assert first_contact(square, wall, np.array([1.9, 0.0])) is None  # stops short
    assert first_contact(square, wall, np.array([0.0, 3.0])) is None  # passes by
    assert separation(square, wall)[0] == pytest.approx(2.0)
    inside = rectangle_corners((2.8, 0.0), (1.0, 1.0))
    assert separation(inside, wall)[0] == pytest.approx(-0.8)  # 0.8 m deep along x
    assert first_contact(inside, wall, np.array([-2.0, 0.0])) is None  # may leave


@settings(max_examples=50, deadline=None)
@given(st.sampled_from(["gen", "gen-clutter", "gen-narrow", "gen-doors"]), st.integers(0, 10_000),
       st.lists(st.tuples(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-5.0, 5.0)),
                min_size=4, max_size=4))
def test_no_command_in_any_generated_world_puts_the_body_inside_an_obstacle(kind, seed, twists):
    """Checked with shapely's polygons, not the engine's own separating axes."""
    from shapely.geometry import Polygon
    from shapely.ops import unary_union
    from shapely.prepared import prep

    world = load_world(f"{kind}:{seed}")
    start = world.sample_start(np.random.default_rng(seed))
    with KinematicSimulator(world, seed=seed, start=start) as sim:
        states = [s for t in twists for s in drive(sim, Twist(*t), 1.0)]
    solid = prep(unary_union([Polygon(poly) for _, poly in world.obstacles()]))
    inside = [s.pose for s in states if solid.intersects(Polygon(
        sim.config.robot.footprint(s.pose)))]
    assert not inside, inside[:3]
