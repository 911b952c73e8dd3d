"""The planner's geometry cannot leave the free space, in any generated room: lanes and
every route hop lie inside the robot centre's free space, the lanes cover the floor it
can reach, routes join any two points of one region, and regions the start cannot
reach are reported. Exact shapely geometry only (no simulator): 12 worlds per regime
(and 6 more for routes) by default, ``ZENCOMP_GEOMETRY_EXAMPLES=150`` for 150 per regime."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, box

from services.controller.lanes import (
    LaneConfig,
    body,
    centre_spaces,
    edge_runs,
    free_space,
    lane_heading,
    lanes,
    minkowski,
    narrow_parts,
    reached_of,
    swept,
    unreachable_m2,
)
from services.controller.sweep_path import lay
from services.controller.transfers import RoutePlanner
from shared.robot import RobotConfig
from shared.seeding import stream
from shared.world_gen import PREFIXES
from shared.world_loader import load_world
from tests.test_plan_worlds import split_room

ROBOT, CONFIG = RobotConfig(), LaneConfig()


def _inside(region, geom) -> bool:
    return region.buffer(1e-6, join_style="mitre").covers(geom)


@pytest.mark.parametrize("prefix", sorted(PREFIXES))
@settings(max_examples=int(os.environ.get("ZENCOMP_GEOMETRY_EXAMPLES", "12")), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 100_000))
def test_lanes_and_routes_stay_in_the_free_space_and_cover_what_it_reaches(prefix, seed):
    world = load_world(f"{prefix}:{seed}")
    start = world.sample_start(stream(seed, "start"))
    heading = lane_heading(world)
    reached = reached_of(centre_spaces(world, ROBOT, heading, CONFIG), start)
    pieces = free_space(world, reached, CONFIG)
    assert all(p.is_valid and _inside(reached, p) for p in pieces)
    laid = lanes(pieces, heading, ROBOT.width_m - CONFIG.overlap_m, CONFIG)
    laid += edge_runs(pieces, laid, ROBOT, heading, CONFIG)
    assert all(_inside(reached, seg) for seg in laid)
    floor = minkowski(reached, body(ROBOT, heading))
    covered = swept(laid, ROBOT, heading).intersection(floor).area
    assert covered >= 0.98 * floor.area
    path, unrouted = lay(reached, laid, (start.x, start.y), 0.06, narrow_parts(reached, 0.2))
    assert unrouted == 0.0
    hops = [LineString([a, b]) for (a, _), (b, _) in zip(path, path[1:], strict=False)
            if math.dist(a, b) > 1e-9]
    assert all(_inside(reached, hop) for hop in hops)
    assert sum(on for _, on in path) == len(laid)  # every lane driven, once


@pytest.mark.parametrize("prefix", sorted(PREFIXES))
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 100_000))
def test_a_route_joins_any_two_points_of_one_region_inside_it(prefix, seed):
    world = load_world(f"{prefix}:{seed}")
    heading = lane_heading(world)
    reached = reached_of(centre_spaces(world, ROBOT, heading, CONFIG),
                         world.sample_start(stream(seed, "start")))
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = reached.bounds
    pts = [tuple(p) for p in rng.uniform((x0, y0), (x1, y1), (400, 2))
           if reached.contains(Point(p))][:6]
    router = RoutePlanner(reached, 0.06)
    for a, b in zip(pts, pts[1:], strict=False):
        route = router.route(a, b)
        assert route is not None and route[0] == a and route[-1] == b
        assert _inside(reached, LineString(route))
        # never shorter than the straight line, and the exact router is never beaten
        exact = router.exact.route(a, b)[1]
        assert exact >= math.dist(a, b) - 1e-9
        assert LineString(route).length <= 1.2 * exact + 1e-9


def test_the_exact_route_round_a_wall_bends_only_at_its_end() -> None:
    free = box(0, 0, 10, 6).difference(box(4, -1, 5, 5))  # a wall with a gap at the top
    route = RoutePlanner(free).route((1.0, 1.0), (8.0, 1.0))
    assert route == [(1.0, 1.0), (4.0, 5.0), (5.0, 5.0), (8.0, 1.0)]
    assert RoutePlanner(free).route((1.0, 1.0), (2.0, 3.0)) == [(1.0, 1.0), (2.0, 3.0)]


def test_a_passage_exists_exactly_when_the_polygon_has_one() -> None:
    """No grid: a 3 mm gap is a way through, a closed wall is not."""
    room = box(0, 0, 10, 6)
    open_gap = room.difference(box(4, -1, 5, 2.0)).difference(box(4, 2.003, 5, 7))
    shut = room.difference(box(4, -1, 5, 7))
    assert RoutePlanner(open_gap).route((1.0, 1.0), (8.0, 1.0)) is not None
    assert RoutePlanner(shut).route((1.0, 1.0), (8.0, 1.0)) is None


def test_a_room_shut_off_by_a_wall_is_reported_and_never_laid_lanes_in(tmp_path) -> None:
    world = load_world(str(split_room(tmp_path, gap_m=0.0)))
    start = world.sample_start(stream(1, "start"))
    heading = lane_heading(world)
    parts = centre_spaces(world, ROBOT, heading, CONFIG)
    assert len(parts) == 2
    reached = reached_of(parts, start)
    pieces = free_space(world, reached, CONFIG)
    laid = lanes(pieces, heading, ROBOT.width_m - CONFIG.overlap_m, CONFIG)
    assert all(seg.bounds[2] < 0.0 for seg in laid)           # the start's half only
    assert reached.bounds[2] < 0.0
    # the far half is 2.9 x 4 m; the body keeps its margin from the walls
    assert 10.0 < unreachable_m2(world, ROBOT, heading, parts, reached) < 11.6
    assert shapely.union_all(pieces).area == pytest.approx(reached.area, rel=1e-3)


def test_a_world_given_by_path_names_its_trials_by_its_file_name() -> None:
    from services.trials.spec import TrialSpec
    spec = TrialSpec(world="rooms/office.toml", seed=3, controller="plan")
    assert spec.trial_id == "coverage-office-plan-s3"
    assert TrialSpec(world="gen-clutter:7", seed=3).trial_id == "coverage-gen-clutter-7-paper-s3"


def test_an_obstacle_over_the_whole_region_leaves_no_path_and_gives_every_lane_up() -> None:
    from services.controller.sweep_path import detour
    free = box(0, 0, 4, 2)
    lanes_in = [LineString([(0.5, 0.5), (3.5, 0.5)]), LineString([(0.5, 1.5), (3.5, 1.5)])]
    path, _ = lay(free, lanes_in, (0.2, 0.2), 0.06)
    _, left, lost_m = detour(free, path, 1, (0.2, 0.2), box(-1, -1, 5, 3), 0.06, 0.05, 0.2)
    assert left == [((0.2, 0.2), False)] and lost_m == pytest.approx(6.0)
