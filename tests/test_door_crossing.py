"""Door crossing in generated two-room worlds: the map-aware ``crossing`` controller goes
A -> B -> A through narrow, wide and end-of-wall doors without a contact; the faithful
state machine succeeds where its door detector sees the door and fails as documented
(docs/activity3.md) where it does not."""

from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from services.controller.crossing import axis_heading, door_normal
from services.controller.doors import PRESETS
from services.lidar.model import LidarModel
from services.perception.door_detector import DoorConfig, detect_doors
from services.trials.lockstep import run_trial
from services.trials.spec import TrialSpec, trial_seed
from shared.geometry import Pose2D, rectangle_corners
from shared.lidar_filters import preprocess
from shared.world import Door
from shared.world_gen import GenSpec, generate, to_toml
from shared.world_loader import load_world


def door_world(seed: int, door_w: float, end_gap_m: float, thick_m: float) -> dict:
    """gen-doors:seed without boxes, its door ``door_w`` wide ``end_gap_m`` from the shared
    wall's west end and that wall ``thick_m`` thick (the side walls reach its middle)."""
    doc = generate(GenSpec(seed=seed, rooms=2, boxes=0))
    x = round(-doc["rooms"][0]["size_m"][0] / 2 + end_gap_m + door_w / 2, 3)
    for wall in doc["walls"]:
        if wall["name"] in ("a_west", "a_east"):
            wall["to"][1] = -0.1
        elif wall["name"] in ("b_west", "b_east"):
            wall["from"][1] = -0.1
        elif wall["name"] == "shared_west":
            wall.update({"to": [round(x - door_w / 2, 4), -0.1], "thickness_m": thick_m})
        elif wall["name"] == "shared_east":
            wall.update({"from": [round(x + door_w / 2, 4), -0.1], "thickness_m": thick_m})
    doc["doors"][0].update({"center": [x, -0.1], "width_m": door_w})
    for patch in doc["patches"]:
        patch["center"][0] = x
    doc["name"] = f"door-{seed}-{door_w}-{end_gap_m}-{thick_m}"
    return doc


def doors_trial(world: str, controller: str = "", preset: str = "paper",
                duration_s: float = 300.0) -> dict:
    """Trial 0 of a ``--seed 1`` door campaign in ``world`` (the published trials' seeds)."""
    return run_trial(TrialSpec(world=world, seed=trial_seed(1, world, 0), preset=preset,
                               duration_s=duration_s, task="doors", index=0,
                               controller=controller))


@pytest.mark.parametrize("world", [
    "gen-doors:34",   # a 0.903 m door, three boxes
    "gen-doors:26",   # 0.925 m, three boxes
    "gen-doors:33",   # 1.291 m
    "gen-doors:14",   # 1.205 m, 1.04 m from the wall's end
    "gen-doors:46",   # 0.922 m, 1.12 m from the end
    "two_rooms_b",
    "built:0.9-0.1-0.1",    # 0.9 m, 0.1 m from the end, in a 0.1 m wall
    "built:1.3-0.15-0.2",   # 1.3 m, 0.15 m from the end, in a 0.2 m wall
])
def test_crossing_goes_a_b_a_through_any_door_without_contact(world, tmp_path) -> None:
    if world.startswith("built:"):
        door_w, gap, thick = map(float, world.removeprefix("built:").split("-"))
        path = tmp_path / "door.toml"
        path.write_text(to_toml(door_world(3, door_w, gap, thick)))
        world = str(path)
    result = doors_trial(world, controller="crossing")
    assert result["success"], result.get("failure") or result.get("error")
    assert result["contacts"] == 0
    times = result["milestones_s"]
    assert times["reached_B"] < times["back_in_A"] < times["reached_A"] < 40.0
    assert {"GOTO_DOOR", "CROSS_DOOR", "GOTO_ROOM_CENTER"} <= set(result["state_s"])
    assert result["crossing_clearance_m"] > 0.1   # the body well clear of the jambs


def test_the_crossing_heading_is_the_door_axis_nearest_the_robot() -> None:
    door = Door("d", (1.0, 0.0), 1.0, 0.0)
    assert door_normal(door, (0.0, 3.0)) @ np.array([0.0, 1.0]) == pytest.approx(1.0)
    assert door_normal(door, (0.0, -3.0)) @ np.array([0.0, 1.0]) == pytest.approx(-1.0)
    assert axis_heading(door, 0.3) == pytest.approx(0.0)
    assert axis_heading(door, 1.2) == pytest.approx(math.pi / 2)
    assert abs(axis_heading(door, -3.0)) == pytest.approx(math.pi)


@pytest.mark.parametrize("preset", ["paper", "final"])
def test_the_faithful_machine_crosses_a_door_its_detector_sees(preset) -> None:
    result = doors_trial("gen-doors:3", preset=preset)   # 1.126 m, mid-wall, no box
    assert result["success"] and result["contacts"] == 0, result["failure"]


@pytest.mark.parametrize("preset", ["paper", "final"])
def test_the_faithful_machine_never_finds_a_door_wider_than_its_window(preset) -> None:
    result = doors_trial("gen-doors:15", preset=preset, duration_s=40.0)   # 1.286 m
    assert result["failure"] == "time limit in GOTO_DOOR"
    assert result["milestones_s"] == {} and result["contacts"] == 0


def test_a_wide_door_leaves_the_machine_a_box_for_a_door() -> None:
    result = doors_trial("gen-doors:13", preset="paper", duration_s=40.0)   # 1.258 m
    assert result["failure"].endswith("in CROSS_DOOR") and result["contacts"] == 1
    world = load_world("gen-doors:13")
    _, x, y = result["first_contact"][0]
    boxes = [Polygon(b.footprint()) for b in world.boxes]
    assert min(b.distance(Point(x, y)) for b in boxes) < 0.05   # it drove into a box


def test_the_detector_window_is_why_wide_doors_go_unseen() -> None:
    world = load_world("gen-doors:15")                    # a 1.286 m door at x = -1.267
    door = np.array(world.doors[0].center)
    pose = Pose2D(float(door[0]), float(world.rooms[0].center[1]), math.pi / 2)
    with LidarModel(world) as lidar:
        pts = preprocess(np.asarray(lidar.scan(pose), float), metric="planar")

    def at_the_door(config: DoorConfig) -> bool:
        return any(np.linalg.norm(pose.transform_points(d.centre[None])[0] - door) < 0.3
                   for d in detect_doors(pts, config))
    assert not at_the_door(PRESETS["paper"].doors)        # 0.8-1.2 m: the original's window
    assert at_the_door(DoorConfig(width_max_m=1.4))


def test_generated_door_worlds_keep_every_box_off_the_room_centres() -> None:
    passage = GenSpec(seed=0).passage_m
    for seed in range(50):   # a box stood 0.01-0.6 m from a centre in seeds 0, 1, 12, 17, 36, 37
        doc = generate(GenSpec(seed=seed, rooms=2))
        for room in doc["rooms"]:
            for box in doc["boxes"]:
                poly = Polygon(rectangle_corners(box["center"], box["size_m"][:2],
                                                 box["yaw_rad"]))
                assert poly.distance(Point(room["center"])) >= passage - 1e-6, (seed, box)
