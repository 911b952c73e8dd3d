"""The lanes of a planned sweep cover the reachable floor of every world, and keep off
every wall and box, before anything drives."""

from __future__ import annotations

import pytest
import shapely
from shapely.geometry import Polygon

from services.controller.lanes import (
    LaneConfig,
    body,
    centre_space,
    lane_heading,
    plan_lanes,
    swept,
)
from services.coverage.floor import FloorGrid, reachability
from shared.config import ConfigError
from shared.robot import RobotConfig
from shared.world_loader import available_worlds, load_world

ROBOT = RobotConfig()


def lanes_of(world):
    heading, config = lane_heading(world), LaneConfig()
    reached = centre_space(world, ROBOT, heading, world.start.pose, config)
    return heading, plan_lanes(world, ROBOT, heading, reached, config)


@pytest.mark.parametrize("name", available_worlds())
def test_the_lanes_sweep_nearly_all_the_reachable_floor_and_touch_nothing(name) -> None:
    world = load_world(name)
    heading, segments = lanes_of(world)
    area = swept(segments, ROBOT, heading)
    # the evaluator's own reachable floor, on its own 5 cm grid
    grid = FloorGrid.around(world, 0.05)
    floor = reachability(world, ROBOT, grid, world.start.pose, 16).floor > 0
    xs, ys = grid.centres()
    covered = shapely.contains_xy(area, xs, ys)
    # the 4 cm kept from walls and boxes costs the outermost 5 cm cells (99.3-100 % at 2 cm)
    assert (covered & floor).sum() >= 0.95 * floor.sum()
    for _, poly in world.obstacles():  # at least the margin from every wall and box
        assert area.distance(Polygon(poly)) >= LaneConfig().margin_m - 1e-6


def test_lanes_lie_along_the_heading_at_most_a_body_width_less_the_overlap_apart() -> None:
    world = load_world("simple")
    heading, segments = lanes_of(world)
    assert heading == 0.0  # the room's long side
    ys = sorted({round(seg.coords[0][1], 6) for seg in segments})
    assert all(abs(seg.coords[0][1] - seg.coords[-1][1]) < 1e-9 for seg in segments)
    gaps = [b - a for a, b in zip(ys, ys[1:], strict=False)]
    assert max(gaps) <= ROBOT.width_m - LaneConfig().overlap_m + 1e-9
    assert body(ROBOT, heading).shape == (4, 2)


def test_lane_settings_are_checked() -> None:
    with pytest.raises(ConfigError):
        LaneConfig(overlap_m=-0.1)
