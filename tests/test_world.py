"""World files: the four shipped worlds load, broken files fail with useful messages."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from shared.seeding import stream
from shared.world import WorldError
from shared.world_loader import available_worlds, load_world

ROOT = Path(__file__).resolve().parent.parent


def test_shipped_worlds_geometry() -> None:
    assert {"simple", "box1", "box2", "two_rooms"} <= set(available_worlds())
    simple = load_world("simple")
    assert len(simple.walls) == 4 and not simple.boxes
    assert simple.rooms[0].size_m == (10.0, 5.0)
    assert all(w.thickness_m == 0.08 and w.height_m == 1.0 for w in simple.walls)
    # the interior is exactly 10 x 5 m: clearance of the centre to the walls is 2.5 m
    assert math.isclose(simple.clearance(np.array([[0.0, 0.0]]))[0], 2.5)
    assert math.isclose(simple.clearance(np.array([[4.0, 0.0]]))[0], 1.0)
    box1, box2 = load_world("box1"), load_world("box2")
    assert [b.center for b in box1.boxes] == [(3.95, 0.2)]
    assert [b.center for b in box2.boxes] == [(3.95, 0.2), (-1.0, 0.9)]
    assert all(b.size_m == (0.6, 0.6, 0.6) for b in box2.boxes)
    two = load_world("two_rooms")
    assert [r.name for r in two.rooms] == ["A", "B"]
    assert two.doors[0].width_m == 1.0
    assert {p.name: p.center[2] for p in two.patches} == {"red": 1.0, "green": 1.34}
    assert all(w.thickness_m == 0.2 and w.height_m == 2.4 for w in two.walls)


def test_two_rooms_door_is_open_and_walls_closed() -> None:
    two = load_world("two_rooms")
    door = two.doors[0]
    # the door centre is free; points of the shared wall either side are solid
    assert two.clearance(np.array([door.center]))[0] >= 0.49
    assert two.clearance(np.array([[-1.5, -1.2], [1.0, -1.2]])).max() == 0.0


@pytest.mark.parametrize("name", ["simple", "box1", "box2", "two_rooms"])
def test_random_starts_keep_clearance_and_depend_on_seed(name: str) -> None:
    world = load_world(name)
    starts = [world.sample_start(stream(seed, "start")) for seed in range(200)]
    xy = np.array([[s.x, s.y] for s in starts])
    assert world.clearance(xy).min() >= 0.5
    lo, hi = np.array(world.start.region_min), np.array(world.start.region_max)
    assert np.all(xy >= lo) and np.all(xy <= hi)
    assert len({(s.x, s.y) for s in starts}) == 200
    again = world.sample_start(stream(7, "start"))
    assert again == starts[7]


BASE = """
name = "t"
[[rooms]]
name = "room"
center = [0.0, 0.0]
size_m = [4.0, 4.0]
[start]
region_min = [-1.5, -1.5]
region_max = [1.5, 1.5]
pose = [0.0, 0.0, 0.0]
[[walls]]
name = "north"
from = [-2.0, 2.05]
to = [2.0, 2.05]
thickness_m = 0.1
height_m = 1.0
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "broken.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, fragments", [
    (BASE + "\n[[boxs]]\nname='b'\n", ["(top level).boxs", "unknown key", "did you mean 'boxes'"]),
    (BASE.replace("thickness_m", "thicknes_m"),
     ["walls[0].thicknes_m", "did you mean 'thickness_m'"]),
    (BASE.replace("thickness_m = 0.1", "thickness_m = 0.0"), ["walls[0].thickness_m", "> 0"]),
    (BASE.replace("to = [2.0, 2.05]", "to = [-2.0, 2.05]"), ["walls[0].to", "degenerate"]),
    (BASE + "[[boxes]]\nname='a'\ncenter=[1.0,1.0]\nsize_m=[0.5,0.5,0.5]\n"
            "[[boxes]]\nname='b'\ncenter=[1.2,1.0]\nsize_m=[0.5,0.5,0.5]\n",
     ["boxes[0] (a)", "overlaps boxes.b"]),
    (BASE + "[[boxes]]\nname='a'\ncenter=[0.0,1.9]\nsize_m=[0.5,0.5,0.5]\n",
     ["boxes[0] (a)", "overlaps walls.north"]),
    (BASE + "[[boxes]]\nname='a'\ncenter=[0.0,0.0]\nsize_m=[0.5,0.5,0.5]\n",
     ["start.pose", "inside an obstacle"]),
    (BASE.replace("region_max = [1.5, 1.5]", "region_max = [-1.5, 1.5]"),
     ["start.region_max", "empty"]),
    (BASE.replace("size_m = [4.0, 4.0]", "size_m = [4.0]"), ["rooms[0].size_m", "list of 2"]),
    (BASE.replace('name = "north"', 'name = 5'), ["walls[0].name", "non-empty string"]),
    (BASE + "[[walls]]\nname='north'\nfrom=[0,0]\nto=[1,0]\nthickness_m=0.1\nheight_m=1\n",
     ["walls[1].name", "duplicate"]),
    ("name = 'x'\n[start]\n", ["(top level).rooms", "missing"]),
    ("name = 'x\n", ["not valid TOML"]),
], ids=["top-key", "table-key", "zero-size", "degenerate", "box-box", "box-wall",
        "start-in-box", "empty-region", "bad-vector", "bad-name", "duplicate", "no-room",
        "toml"])
def test_broken_worlds_name_file_key_and_fix(tmp_path: Path, text: str, fragments) -> None:
    path = write(tmp_path, text)
    with pytest.raises(WorldError) as info:
        load_world(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message
    if "not valid TOML" not in message:
        assert "fix:" in message


def test_region_without_free_floor_is_rejected(tmp_path: Path) -> None:
    text = BASE.replace("region_min = [-1.5, -1.5]", "region_min = [-0.2, 1.6]").replace(
        "region_max = [1.5, 1.5]", "region_max = [0.2, 1.9]")
    with pytest.raises(WorldError, match="no point of the region"):
        load_world(write(tmp_path, text))


def test_unknown_world_name_suggests() -> None:
    with pytest.raises(WorldError, match="did you mean 'box1'"):
        load_world("boxx1")
