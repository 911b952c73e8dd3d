"""Five more regimes of generated worlds, drawn from one seed like ``gen:S``.

:func:`shared.world_gen.generate` hands a spec with a ``regime`` here; each regime is
drawn from the seed's ``world`` stream with world_gen's walls, doors, patches and box
placement. B is the robot body's narrow side (0.44 m, its width). All uniform, drawn in
this order (``--size`` and ``--boxes`` replace the first room's size and the count):

* ``clutter`` (``gen-clutter:S``): one room 8-12 x 6-9 m, walls 0.08 m thick and 1 m
  high; 5-10 boxes, each half the time a desk or shelf (1.2-2.4 x 0.3-0.6 m, heading
  0-180 degrees), else a box (sides 0.3-1 m, heading 0-90 degrees); height 0.4-1 m; a
  passage B + 0.02 m to 1 m. A box keeps its passage from the walls, and the larger of
  the two passages from each box placed before it, so no two obstacles touch and every
  gap admits the body; a box with no place in 200 draws is left out.
* ``narrow`` (``gen-narrow:S``): one room 8-12 x 5-8 m (walls 0.08 m, 1 m) split across
  its width by 1-2 internal walls 0.08-0.2 m thick into parts at least 2.5 m wide (the
  spare width shared by uniform weights); each internal wall has one gap B + 0.02 m to
  B + 0.3 m wide, 1 m or more from its ends, and half the gaps are corridors 0.6-1.5 m
  long (two stubs along the gap's sides); 0-2 boxes as in ``gen:S``, 1.5 m from the gaps.
* ``l`` (``gen-l:S``): an open L plan, walls (0.08 m, 1 m) on its outline only: a base
  7-12 x 3-5 m, and on its north side an arm 2.5 m to (base - 3 m) wide and 3-6 m deep,
  at the west end or (half the time) the east end; 0-3 boxes as in ``gen:S``.
* ``u`` (``gen-u:S``): an open U plan: a base 8-12 x 2.5-4.5 m with a west and an east
  arm on its north side, each 2.5 m to (base - 1.5 m) / 2 wide and 2.5-5 m deep; 0-3
  boxes as in ``gen:S``.
* ``doors3`` (``gen-doors3:S``): rooms A, B, C in a row, south to north, 6-10 m wide and
  each 3.5-5 m deep; walls 0.1-0.2 m thick (one thickness) and 2.4 m high; door A-B,
  then door B-C, each 0.9-1.3 m wide anywhere along its wall 1 m from the ends (door B-C
  also off the stretch behind B's patch); the door task's red patch on A's south wall and
  green one on B's north wall, in line with door A-B; 0-3 boxes as in ``gen-doors:S``
  (also ``passage_m`` from each room's centre).

Rooms are the plan's rectangles; an L or U lists two or three that abut where the floor
runs on. Start: the region is the first room less 0.5 m (``narrow``: the whole room),
the pose its centre facing east (``doors3``: north), or, within 0.6 m of a wall or a box,
the point of a 0.25 m grid over the region nearest the centre that is not.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shared.config import ConfigError
from shared.geometry import points_polygons_distance, rectangle_corners
from shared.robot import RobotConfig
from shared.world import Box, Wall
from shared.world_gen import (
    GenSpec,
    _box,
    _box_walls,
    _find_place,
    _grown_clear,
    _place_boxes,
    _start,
    _wall,
)
from shared.world_plans import (
    LOW_M,
    THIN_M,
    Doors3Config,
    PlanConfig,
    Range,
    _check_ranges,
    _count,
    _draw,
    _l_plan,
    _room,
    _size,
    _three_rooms,
    _u_plan,
)

BODY_M = min(RobotConfig().width_m, RobotConfig().length_m)  # 0.44 m: the body's narrow side
START_CLEARANCE_M = 0.6            # the start pose keeps this from walls and boxes
START_GRID_M = 0.25


@dataclass(frozen=True)
class ClutterConfig:
    """The ``clutter`` regime's distributions."""

    width_m: Range = (8.0, 12.0)
    depth_m: Range = (6.0, 9.0)
    boxes: tuple[int, int] = (5, 10)
    desk_share: float = 0.5
    desk_long_m: Range = (1.2, 2.4)
    desk_short_m: Range = (0.3, 0.6)
    box_side_m: Range = (0.3, 1.0)
    height_m: Range = (0.4, 1.0)
    passage_m: Range = (round(BODY_M + 0.02, 3), 1.0)

    __post_init__ = _check_ranges


@dataclass(frozen=True)
class NarrowConfig:
    """The ``narrow`` regime's distributions."""

    width_m: Range = (8.0, 12.0)
    depth_m: Range = (5.0, 8.0)
    walls: tuple[int, int] = (1, 2)
    thickness_m: Range = (0.08, 0.2)
    min_part_m: float = 2.5
    gap_m: Range = (round(BODY_M + 0.02, 3), round(BODY_M + 0.3, 3))
    gap_from_end_m: float = 1.0
    corridor_share: float = 0.5
    corridor_m: Range = (0.6, 1.5)
    boxes: tuple[int, int] = (0, 2)

    __post_init__ = _check_ranges


def _footprints(walls: list[dict], boxes: list[dict]) -> np.ndarray:
    polys = [Wall(w["name"], tuple(w["from"]), tuple(w["to"]), w["thickness_m"],
                  w["height_m"]).footprint() for w in walls]
    polys += [Box(b["name"], tuple(b["center"]), tuple(b["size_m"]), b["yaw_rad"]).footprint()
              for b in boxes]
    return np.array(polys, dtype=float).reshape(-1, 4, 2)


def _keeps_passages(c: tuple[float, float], size: tuple[float, float], yaw: float,
                    passage_m: float, room: tuple[float, ...],
                    others: list[tuple[np.ndarray, float]]) -> bool:
    """Whether a box at ``c`` keeps ``passage_m`` inside the room (from its walls) and, from
    each placed (polygon, passage), the larger of the two passages."""
    c = (round(c[0], 4), round(c[1], 4))  # the geometry the document will hold
    grown = rectangle_corners(c, (size[0] + 2 * passage_m, size[1] + 2 * passage_m), yaw)
    (lx, ly), (hx, hy) = grown.min(axis=0), grown.max(axis=0)
    if lx < room[0] or ly < room[1] or hx > room[2] or hy > room[3]:
        return False
    gaps = sorted({max(passage_m, q) for _, q in others})
    return all(_grown_clear(c, size, yaw, gap, [poly for poly, q in others
                                                if max(passage_m, q) == gap]) for gap in gaps)


def _clutter(spec: GenSpec, rng: np.random.Generator, cfg: ClutterConfig) -> dict:
    w, d = _size(spec, rng, cfg.width_m, cfg.depth_m)
    count = _count(spec, rng, cfg.boxes)
    room = (-w / 2, -d / 2, w / 2, d / 2)
    others: list[tuple[np.ndarray, float]] = []
    boxes: list[dict] = []
    for k in range(count):
        desk = rng.uniform() < cfg.desk_share
        if desk:
            size = (_draw(rng, cfg.desk_long_m, 3), _draw(rng, cfg.desk_short_m, 3))
            yaw = _draw(rng, (0.0, math.pi), 4)
        else:
            size = (_draw(rng, cfg.box_side_m, 3), _draw(rng, cfg.box_side_m, 3))
            yaw = _draw(rng, (0.0, math.pi / 2), 4)
        height, passage = _draw(rng, cfg.height_m, 3), _draw(rng, cfg.passage_m, 3)
        fits = functools.partial(_keeps_passages, size=size, yaw=yaw, passage_m=passage,
                                 room=room, others=list(others))
        c = _find_place(rng, room, passage + min(size) / 2, fits)
        if c is not None:
            box = _box(f"{'desk' if desk else 'box'}_{k}", c, *size, height, yaw)
            boxes.append(box)
            others.append((_footprints([], [box])[0], passage))
    desks = sum(b["name"].startswith("desk") for b in boxes)
    return {"name": spec.name, "description": f"generated clutter: {w} x {d} m, {len(boxes)} "
                                               f"boxes ({desks} desks or shelves)",
            "rooms": [_room("room", *room)], "walls": _box_walls(*room, THIN_M, LOW_M, ""),
            "boxes": boxes, "start": _start(*room, 0.0)}


def _narrow(spec: GenSpec, rng: np.random.Generator, cfg: NarrowConfig) -> dict:
    w, d = _size(spec, rng, cfg.width_m, cfg.depth_m)
    x0, y0, x1, y1 = -w / 2, -d / 2, w / 2, d / 2
    walls = _box_walls(x0, y0, x1, y1, THIN_M, LOW_M, "")
    n = int(rng.integers(cfg.walls[0], cfg.walls[1] + 1))
    t = _draw(rng, cfg.thickness_m, 3)
    spare = w - n * t - (n + 1) * cfg.min_part_m
    if spare < 0 or d < 2 * cfg.gap_from_end_m + cfg.gap_m[1]:
        raise ConfigError(f"{spec.name}: a {w} x {d} m room has no room for {n + 1} parts "
                          f"{cfg.min_part_m} m wide")
    weights = rng.uniform(0.0, 1.0, n + 1)
    parts, clear, left, gaps = [], [], x0, []
    for i in range(n):
        right = round(left + cfg.min_part_m + spare * weights[i] / weights.sum(), 3)
        parts.append((left, y0, right, y1))
        xw, g = right + t / 2, _draw(rng, cfg.gap_m, 3)
        gy = _draw(rng, (y0 + cfg.gap_from_end_m + g / 2, y1 - cfg.gap_from_end_m - g / 2), 3)
        lo, hi = gy - g / 2, gy + g / 2
        walls += [_wall(f"inner{i}_south", (xw, y0 - THIN_M / 2), (xw, lo), t, LOW_M),
                  _wall(f"inner{i}_north", (xw, hi), (xw, y1 + THIN_M / 2), t, LOW_M)]
        length = t
        if rng.uniform() < cfg.corridor_share:
            length = _draw(rng, cfg.corridor_m, 3)
            walls += [_wall(f"inner{i}_{side}", (xw - length / 2, y), (xw + length / 2, y), t,
                            LOW_M) for side, y in (("stub_south", lo - t / 2),
                                                   ("stub_north", hi + t / 2))]
        clear.append(rectangle_corners((xw, gy), (length + 3.0, g + 3.0), 0.0))
        gaps.append(f"{g:.3f} m{' corridor' if length > t else ''}")
        left = right + t
    parts.append((left, y0, x1, y1))
    boxes = _place_boxes(rng, _count(spec, rng, cfg.boxes), parts, clear, spec.passage_m)
    return {"name": spec.name, "description": f"generated narrow: {w} x {d} m in {n + 1} "
                                               f"parts, gaps {', '.join(gaps)}; {len(boxes)} boxes",
            "rooms": [_room("room", x0, y0, x1, y1)], "walls": walls, "boxes": boxes,
            "start": _start(x0, y0, x1, y1, 0.0)}


def _settle_start(doc: dict) -> None:
    """Move a start pose that is near a wall or a box to the nearest free grid point."""
    start = doc["start"]
    polys = _footprints(doc["walls"], doc["boxes"])

    def clearance(points: np.ndarray) -> np.ndarray:
        return points_polygons_distance(points, polys).min(axis=0)
    pose = np.array(start["pose"][:2])
    if clearance(pose[None])[0] >= START_CLEARANCE_M:
        return
    lo, hi = start["region_min"], start["region_max"]
    gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1e-9, START_GRID_M),
                         np.arange(lo[1], hi[1] + 1e-9, START_GRID_M))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    free = grid[clearance(grid) >= START_CLEARANCE_M]
    if not len(free):
        raise ConfigError(f"{doc['name']}: no start {START_CLEARANCE_M} m from every obstacle")
    best = free[int(np.argmin(np.linalg.norm(free - pose, axis=1)))]
    start["pose"][:2] = [round(float(best[0]), 4), round(float(best[1]), 4)]


Builder = Callable[[GenSpec, np.random.Generator, object], dict]
BUILDERS: dict[str, tuple[Builder, object]] = {
    "clutter": (_clutter, ClutterConfig()), "narrow": (_narrow, NarrowConfig()),
    "l": (_l_plan, PlanConfig()), "u": (_u_plan, PlanConfig()),
    "doors3": (_three_rooms, Doors3Config())}


def build(spec: GenSpec, rng: np.random.Generator, config: object | None = None) -> dict:
    """The world document of ``spec.regime`` from ``rng`` (the default distributions unless
    ``config``, that regime's config, is given)."""
    builder, default = BUILDERS[spec.regime]
    doc = builder(spec, rng, config or default)
    _settle_start(doc)
    return doc
