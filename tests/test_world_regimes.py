"""The generated-world regimes (clutter, narrow, l, u, doors3): valid, gap-true, reachable.

Geometry only (shapely and numpy), except one simulator build per regime. The floor is
checked for a body-sized robot in its configuration space: at each heading, where the
body's centre may be (obstacles grown by the body turned to that heading); where it may
turn on the spot (obstacles grown by its circumscribed radius); and headings enough to
cross every gap narrower than that turning circle (each such gap's own direction).
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import nearest_points

from services.cli.main import main
from services.coverage.floor import FloorGrid, reachability
from services.sim.simulator import Simulator
from shared.config import ConfigError
from shared.geometry import Pose2D
from shared.robot import RobotConfig
from shared.world import Room, StartRegion, Wall, World
from shared.world_gen import REGIMES, GenSpec, expand_names, generate, parse_name, to_toml
from shared.world_loader import load_world
from shared.world_regimes import BUILDERS, ClutterConfig
from shared.world_schema import parse_world

ROBOT = RobotConfig()
MIN_GAP_M = min(ROBOT.width_m, ROBOT.length_m) + 0.02   # 0.46 m: body + 2 cm
TURN_M = ROBOT.circumscribed_radius_m + 0.002            # a polygonal circle's shortfall
SEEDS = st.integers(0, 2**31 - 1)
# seeds per regime: 20 keep the file near 15 s on two shared cores; 200 each were checked
# once with ZENCOMP_REGIME_EXAMPLES=200
EXAMPLES = int(os.environ.get("ZENCOMP_REGIME_EXAMPLES", "12"))


def world_of(regime: str, seed: int) -> tuple[dict, World]:
    doc = generate(GenSpec(seed=seed, regime=regime))
    return doc, parse_world(doc, Path(doc["name"]))  # raises on overlaps, a bad start


def shapes(world: World) -> list[tuple[str, Polygon]]:
    return [(name, Polygon(poly)) for name, poly in world.obstacles()]


def gaps(world: World) -> list[tuple[str, str, float]]:
    """(a, b, free gap) for each pair of obstacles with free floor between them: pairs
    whose nearest points are joined through other solids (a wall between two rooms'
    side walls) have no gap of their own."""
    solids = shapes(world)
    union = shapely.union_all([p for _, p in solids]).buffer(1e-6)
    out = []
    for i, (na, a) in enumerate(solids):
        for nb, b in solids[i + 1:]:
            d = a.distance(b)
            if d > 1e-6 and not union.contains(LineString(nearest_points(a, b))):
                out.append((na, nb, d))
            elif d <= 1e-6 and (na.startswith("boxes") or nb.startswith("boxes")):
                out.append((na, nb, d))  # a box touching anything is a closed gap
    return out


def crossing_headings(world: World) -> list[float]:
    """0, 90 degrees and, for each gap narrower than the turning circle, its direction."""
    solids = [p for _, p in shapes(world)]
    headings = [0.0, math.pi / 2]
    for i, a in enumerate(solids):
        for b in solids[i + 1:]:
            if 1e-6 < a.distance(b) < 2 * TURN_M:
                p, q = nearest_points(a, b)
                headings.append((math.atan2(q.y - p.y, q.x - p.x) + math.pi / 2) % math.pi)
    return sorted({round(h, 3) % round(math.pi, 3) for h in headings})


def parts(geom) -> list[Polygon]:
    return [g for g in getattr(geom, "geoms", [geom]) if g.area > 1e-4]


def floor_graph(world: World, headings: list[float] | None = None
                ) -> tuple[list[list[Polygon]], Polygon]:
    """The free-pose regions over the rooms' floor grouped by reachability, and the floor.

    A region is where the body's centre may be at one heading, or where it may turn on
    the spot; the robot passes from a heading's region to another's only through a
    turning region (which lies inside every heading's free space)."""
    floor = shapely.union_all([Polygon(r.footprint()) for r in world.rooms])
    area = floor.envelope.buffer(1.5, join_style="mitre")
    polys = np.array([p for _, p in world.obstacles()])
    solid = shapely.union_all(shapely.buffer(shapely.polygons(polys), TURN_M))
    turning = [r for r in parts(area.difference(solid)) if r.intersects(floor)]
    nodes, group = list(turning), list(range(len(turning)))

    def root(i: int) -> int:
        while group[i] != i:
            i = group[i]
        return i
    for h in crossing_headings(world) if headings is None else headings:
        body = ROBOT.footprint(Pose2D(0.0, 0.0, h))
        sums = (polys[:, :, None, :] - body[None, None]).reshape(-1, 2)  # Minkowski, -body
        grown = shapely.convex_hull(shapely.multipoints(sums, indices=np.repeat(
            np.arange(len(polys)), 16)))
        for region in parts(area.difference(shapely.union_all(grown))):
            if region.intersects(floor):
                nodes.append(region)
                group.append(len(group))
                for k, turn in enumerate(turning):
                    if region.contains(turn.representative_point()):
                        group[root(k)] = root(len(group) - 1)
    sets: dict[int, list[Polygon]] = {}
    for i, region in enumerate(nodes):
        sets.setdefault(root(i), []).append(region)
    return list(sets.values()), floor


def split_room(gap_m: float, yaw: float = math.radians(30)) -> World:
    """An 8 x 6 m room cut by a wall turned ``yaw`` with a gap ``gap_m`` wide in it."""
    x0, y0, x1, y1, t = -4.0, -3.0, 4.0, 3.0, 0.08
    walls = [Wall("s", (x0 - t, y0 - t / 2), (x1 + t, y0 - t / 2), t, 1.0),
             Wall("n", (x0 - t, y1 + t / 2), (x1 + t, y1 + t / 2), t, 1.0),
             Wall("w", (x0 - t / 2, y0), (x0 - t / 2, y1), t, 1.0),
             Wall("e", (x1 + t / 2, y0), (x1 + t / 2, y1), t, 1.0)]
    u = np.array([-math.sin(yaw), math.cos(yaw)])  # along the cutting wall
    walls += [Wall("cut_a", tuple(-8 * u), tuple(-gap_m / 2 * u), 0.1, 1.0),
              Wall("cut_b", tuple(gap_m / 2 * u), tuple(8 * u), 0.1, 1.0)]
    return World("split", "", None, tuple(walls), (), (), (), (Room("room", (0.0, 0.0),
                 (8.0, 6.0)),), StartRegion((-3.5, -2.5), (3.5, 2.5), Pose2D(-3.0, 0.0, 0.0)))


def test_the_floor_check_closes_a_gap_the_body_cannot_pass() -> None:
    """Not trivially true: a turned gap a little narrower than the body (0.44 m) splits
    the floor; a little wider joins it, but only through the gap's own heading."""
    for gap, pieces in ((0.40, 2), (0.43, 2), (0.45, 1), (0.47, 1), (0.80, 1)):
        world = split_room(gap)
        assert len(floor_graph(world)[0]) == pieces, gap
        if gap < 2 * TURN_M:
            assert len(floor_graph(world, headings=[0.0, math.pi / 2])[0]) == 2, gap
            assert len(floor_graph(world, headings=[])[0]) == 2, gap
    assert gaps(split_room(0.43))[-1][2] == pytest.approx(0.43, abs=1e-6)


def test_the_regimes_are_named_and_refuse_nonsense() -> None:
    assert set(BUILDERS) == set(REGIMES)
    for regime in REGIMES:
        spec = parse_name(f"gen-{regime}:5")
        assert spec == GenSpec(seed=5, regime=regime) and spec.name == f"gen-{regime}:5"
    assert expand_names(("gen-u:1-2", "gen-doors3:4")) == ("gen-u:1", "gen-u:2", "gen-doors3:4")
    assert parse_name("gen:7") == GenSpec(seed=7) and parse_name("gen-doors:7").rooms == 2
    with pytest.raises(ConfigError):
        GenSpec(seed=1, regime="maze")
    with pytest.raises(ConfigError):
        GenSpec(seed=1, regime="l", rooms=2)
    with pytest.raises(ConfigError):
        ClutterConfig(passage_m=(1.0, 0.5))
    with pytest.raises(ConfigError, match="gen-u"):
        generate(GenSpec(seed=1, regime="u", size_m=(4.0, 3.0)))
    doc = generate(GenSpec(seed=4, regime="clutter", size_m=(9.0, 7.0), boxes=2))
    assert doc["rooms"][0]["size_m"] == [9.0, 7.0] and len(doc["boxes"]) <= 2


def check_world(regime: str, seed: int) -> None:
    doc, world = world_of(regime, seed)
    assert generate(GenSpec(seed=seed, regime=regime)) == doc    # same seed, same world
    assert tomllib.loads(to_toml(doc)) == doc
    found = gaps(world)
    assert all(d >= MIN_GAP_M - 1e-6 for _, _, d in found), (seed, min(found, key=lambda g: g[2]))
    groups, floor = floor_graph(world)
    assert len(groups) == 1, (seed, [sum(r.area for r in g) for g in groups])  # one floor
    reached = shapely.union_all(groups[0])
    assert floor.buffer(0.2).contains(reached)                  # never outside the walls
    assert all(reached.intersects(Polygon(r.footprint())) for r in world.rooms)
    pose = world.sample_start(np.random.default_rng(seed))
    body = Polygon(ROBOT.footprint(pose))
    assert reached.contains(Point(pose.x, pose.y)) and floor.contains(body)
    assert all(body.distance(p) > 0.1 for _, p in shapes(world))  # start in free space
    walls_gaps = [d for a, b, d in found if a.startswith("walls") and b.startswith("walls")]
    if regime == "clutter":
        assert 1 <= len(world.boxes) <= 10 and len(world.rooms) == 1
    elif regime == "narrow":  # its gaps are near the body's width
        assert MIN_GAP_M - 1e-6 <= min(walls_gaps) <= MIN_GAP_M + 0.28 + 1e-6, seed
    elif regime in ("l", "u"):
        assert len(world.rooms) == {"l": 2, "u": 3}[regime] and not world.doors
    else:
        assert len(world.rooms) == 3 and len(world.doors) == 2
        assert all(0.9 <= door.width_m <= 1.3 for door in world.doors)
        assert [p.name for p in world.patches] == ["red", "green"]


@pytest.mark.parametrize("regime", REGIMES)
@settings(max_examples=EXAMPLES)
@given(seed=SEEDS)
def test_every_world_validates_keeps_its_gaps_and_is_one_floor(regime, seed) -> None:
    check_world(regime, seed)


def test_narrow_parts_join_only_through_gaps_the_body_must_line_up_for() -> None:
    """The narrow regime's gaps are narrower than the robot's turning circle: without
    crossing headings its parts fall apart (so the one-floor check above has work)."""
    for seed in range(4):
        world = world_of("narrow", seed)[1]
        assert len(floor_graph(world, headings=[])[0]) >= 2, seed
        assert len(floor_graph(world)[0]) == 1, seed


@pytest.mark.parametrize("regime", REGIMES)
def test_the_coverage_floor_spans_every_room(regime) -> None:
    """The coverage evaluator's reachable floor (5 cm cells) runs over every rectangle of
    an open plan and through every gap: each room's free floor is nearly all reachable."""
    for seed in range(2):
        world = world_of(regime, seed)[1]
        grid = FloorGrid.around(world, 0.05)
        reach = reachability(world, ROBOT, grid, world.start.pose)
        xs, ys = grid.centres()
        for room in world.rooms:
            (x0, y0), (x1, y1) = room.footprint().min(axis=0), room.footprint().max(axis=0)
            inside = (xs > x0) & (xs < x1) & (ys > y0) & (ys < y1)
            free = inside & ~shapely.contains_xy(shapely.union_all(
                [p for _, p in shapes(world)]), xs, ys)
            share = (reach.floor.astype(bool) & free).sum() / free.sum()
            assert share > 0.95, (regime, seed, room.name, share)


@pytest.mark.parametrize("regime", REGIMES)
def test_each_regime_builds_in_the_simulator(regime) -> None:
    world = load_world(f"gen-{regime}:3")
    with Simulator(world) as sim:
        states = [sim.tick() for _ in range(30)]
        assert len(sim.bodies) == 1 + len(world.walls) + len(world.boxes) + len(world.patches)
    assert states[-1].contacts == 0 and world.name == f"gen-{regime}:3"
    assert states[-1].pose.distance_to(world.start.pose) < 1e-3  # standing, not pushed out


def test_the_command_writes_a_regime(tmp_path) -> None:
    out = tmp_path / "w.toml"
    assert main(["world", "generate", "--seed", "9", "--regime", "doors3", "--out",
                 str(out)]) == 0
    assert out.read_text() == to_toml(generate(GenSpec(seed=9, regime="doors3")))
    assert len(load_world(out).doors) == 2
    assert main(["world", "generate", "--seed", "9", "--regime", "l", "--rooms", "2"]) == 2


def test_a_world_file_holds_any_value_as_toml_reads_it_back() -> None:
    """Booleans, quotes and backslashes survive (a hand-written writer put ``True``)."""
    doc = {"name": 'odd "name" \\ here', "description": "x", "start": {"yaw_rad": 0.5},
           "boxes": [{"name": "b", "movable": True, "size_m": [0.5, 0.5]}]}
    text = to_toml(doc)
    assert "movable = true" in text
    assert tomllib.loads(text) == doc
