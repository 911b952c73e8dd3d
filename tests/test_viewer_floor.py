"""The web view draws the swept floor and the visited tiles on the floor only.

The swept floor is a stroke of the body's width along the true trail, and the original's
tile grid lies half a tile toward -x and -y (0.25 m into and past box1's west and south
walls): the page clips both to the rooms and door openings the hello sends as ``floor``,
and draws the walls, boxes, patches and doors over them.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from shapely.geometry import Polygon, box
from shapely.ops import unary_union

from services.viewer.world_json import world_json
from shared.tiles import room_tiles
from shared.world_loader import available_worlds, load_world

WORLDS = [*available_worlds(), "gen:3", "gen-doors:3", "gen-l:3", "gen-u:3", "gen-doors3:3"]


def union(polygons) -> Polygon:
    return unary_union([Polygon(p) for p in polygons])


@pytest.mark.parametrize("name", WORLDS)
def test_the_floor_sent_to_the_page_lies_within_the_walls_and_joins_the_rooms(name) -> None:
    sent = world_json(load_world(name))
    floor, walls = union(sent["floor"]), union(sent["walls"])
    assert floor.intersection(walls).area < 1e-6  # no floor drawn under a wall
    assert all(Polygon(p).exterior.is_ccw for p in sent["floor"])  # one nonzero clip path
    assert floor.geom_type == "Polygon"  # the door openings join the rooms into one floor
    assert floor.contains(union(r["polygon"] for r in sent["rooms"]).buffer(-1e-6))


def test_box1_s_tiles_reach_past_its_walls_and_clipped_stay_on_the_floor() -> None:
    world = load_world("box1")
    floor = union(world_json(world)["floor"])
    assert floor.equals(box(-5.0, -2.5, 5.0, 2.5))  # the interior, wall face to wall face
    [grid] = room_tiles(world)
    x0, y0 = grid.origin
    rows, cols = grid.shape
    tiles = box(x0, y0, x0 + cols * grid.tile_m, y0 + rows * grid.tile_m)
    assert (x0, y0) == (-5.25, -2.75)  # 0.25 m past the west and south wall faces
    assert tiles.difference(floor).area > 1.0 and floor.contains(tiles.intersection(floor))


# a trail hugging every wall as close as the body lets the base frame come (its back on
# the wall: 0.189 m), every tile visited, and nothing else drawn; then the pixels that
# differ from the floor and structure alone, off the floor and on it
PROBE = """(() => {
  drawScanWorld = () => {}; drawRobot = () => {};
  const c = 0.189, t = [], loop = [[-5 + c, -2.5 + c], [5 - c, -2.5 + c], [5 - c, 2.5 - c],
                                   [-5 + c, 2.5 - c], [-5 + c, -2.5 + c]];
  for (let k = 0; k + 1 < loop.length; k++)
    for (let s = 0; s <= 1; s += 0.01)
      t.push([loop[k][0] + s * (loop[k + 1][0] - loop[k][0]),
              loop[k][1] + s * (loop[k + 1][1] - loop[k][1])]);
  const g = zencomp.state.grids[0], tiles = [];
  for (let r = 0; r < g.shape[0]; r++)
    for (let q = 0; q < g.shape[1]; q++) tiles.push([0, r, q]);
  zencomp.state.trail = t; layout();
  zencomp.state.frame = { ...zencomp.state.frame, tiles };
  render();
  const v = zencomp.view, w = v.canvas.width, h = v.canvas.height;
  const drawn = v.canvas.getContext("2d").getImageData(0, 0, w, h).data;
  const ref = document.createElement("canvas"); ref.width = w; ref.height = h;
  const rc = ref.getContext("2d");
  rc.drawImage(staticLayer, 0, 0); rc.drawImage(structureLayer, 0, 0);
  const plain = rc.getImageData(0, 0, w, h).data, edge = 2 / v.scale;
  let off = 0, on = 0;
  for (let j = 0; j < h; j++) for (let i = 0; i < w; i++) {
    const x = (i + 0.5 - v.ox) / v.scale, y = (v.oy - j - 0.5) / v.scale;
    const k = 4 * (j * w + i);
    const differs = [0, 1, 2].some(n => drawn[k + n] !== plain[k + n]);
    if (Math.abs(x) > 5 + edge || Math.abs(y) > 2.5 + edge) off += differs;
    else if (Math.abs(x) < 5 - edge && Math.abs(y) < 2.5 - edge) on += differs;
  }
  return [off, on];
})()"""


@pytest.fixture(scope="module")
def page_on_box1(tmp_path_factory) -> Iterator:
    from tests.browser import Chromium, chromium_path
    from tests.test_viewer_page import Stack, open_page
    if chromium_path() is None:
        pytest.skip("no chromium here")
    browser = Chromium(width=1440, height=1000)
    stack = Stack(tmp_path_factory.mktemp("floor"), "--world", "box1", "--behaviour", "none")
    try:
        page, target = open_page(browser, stack, "zencomp.state.frame.pose")
        yield page
        page.close()
        browser.close_target(target)
    finally:
        stack.close()
        browser.close()


@pytest.mark.integration
def test_the_page_draws_nothing_of_the_swept_floor_or_tiles_off_the_floor(page_on_box1) -> None:
    off, on = page_on_box1.evaluate(PROBE)
    assert on > 10000, "the swept floor and the tiles were not drawn"
    assert off == 0, f"{off} pixels of the swept floor or the tiles drawn off the floor"
    assert page_on_box1.errors == []
