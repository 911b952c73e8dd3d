"""Generated worlds: rooms nobody tuned a controller for, drawn from one seed.

``generate(GenSpec(seed=...))`` returns a world document (the dict a world file
decodes to), so a generated world is validated by the same schema as a written one
and can be saved as TOML. The distributions, all uniform and drawn in this order
from the seed's ``world`` stream:

* room interior: width 6-12 m, depth 4-7 m (one room); with two rooms, the width
  6-10 m and each depth 3.5-5 m, room A south of room B, sharing one wall;
* walls 0.08 m thick and 1 m high (one room), 0.2 m and 2.4 m (two rooms);
* boxes: 0-3 unless given; sides 0.3-1.0 m, height 0.4-1.0 m, heading 0 or
  (half the time) 0-90 degrees; placed uniformly where the box keeps ``passage_m``
  from the walls and the other boxes (and, with two rooms, 1.5 m from the door and
  the patches and ``passage_m`` from each room's centre), so the whole floor stays
  reachable; a box that finds no room in 200 draws is left out;
* door (two rooms): 0.9-1.3 m wide, anywhere along the shared wall 1 m from its
  ends; a red patch on room A's far wall and a green one on room B's, in line with
  the door, as the door task expects.

Names: ``gen:S`` is the one-room world of seed ``S`` and ``gen-doors:S`` the
two-room one, both with the default distributions. The other regimes (``gen-clutter:S``,
``gen-narrow:S``, ``gen-l:S``, ``gen-u:S``, ``gen-doors3:S``) are drawn by
:mod:`shared.world_regimes`, which documents their distributions.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import tomli_w

from shared.config import ConfigError
from shared.geometry import convex_overlap_depth, rectangle_corners
from shared.seeding import stream

REGIMES = ("clutter", "narrow", "l", "u", "doors3")  # built by shared.world_regimes
# world-name prefix -> (rooms, regime)
PREFIXES = {"gen": (1, ""), "gen-doors": (2, ""), **{f"gen-{r}": (1, r) for r in REGIMES}}
PLACE_TRIES = 200


@dataclass(frozen=True)
class GenSpec:
    """What to generate; ``None`` draws it from the documented distribution."""

    seed: int
    size_m: tuple[float, float] | None = None   # interior of the (first) room
    boxes: int | None = None
    rooms: int = 1
    passage_m: float = 0.8                       # free gap kept round every box
    regime: str = ""                             # one of REGIMES ("": by ``rooms``)

    def __post_init__(self) -> None:
        if self.seed < 0 or self.rooms not in (1, 2) or not self.passage_m > 0:
            raise ConfigError("GenSpec: seed must be >= 0, rooms 1 or 2 and passage_m > 0")
        if self.regime and (self.regime not in REGIMES or self.rooms != 1):
            raise ConfigError(f"GenSpec.regime {self.regime!r}: one of {', '.join(REGIMES)}, "
                              "with rooms left at 1 (the regime sets the rooms)")
        if self.size_m is not None and not (3.0 <= min(self.size_m) <= max(self.size_m) <= 40):
            raise ConfigError(f"GenSpec.size_m {self.size_m}: each side 3-40 m")
        if self.boxes is not None and not 0 <= self.boxes <= 30:
            raise ConfigError(f"GenSpec.boxes {self.boxes}: 0-30")

    @property
    def name(self) -> str:
        if self.regime:
            return f"gen-{self.regime}:{self.seed}"
        return f"{'gen' if self.rooms == 1 else 'gen-doors'}:{self.seed}"


def _wall(name: str, a: tuple[float, float], b: tuple[float, float], thick: float,
          high: float) -> dict:
    return {"name": name, "from": [round(a[0], 4), round(a[1], 4)],
            "to": [round(b[0], 4), round(b[1], 4)], "thickness_m": thick, "height_m": high}


def _box_walls(x0: float, y0: float, x1: float, y1: float, thick: float, high: float,
               prefix: str, skip: tuple[str, ...] = ()) -> list[dict]:
    """Four walls round the interior [x0, x1] x [y0, y1] (centre lines outside it)."""
    h = thick / 2
    sides = {"south": ((x0 - thick, y0 - h), (x1 + thick, y0 - h)),
             "north": ((x0 - thick, y1 + h), (x1 + thick, y1 + h)),
             "west": ((x0 - h, y0), (x0 - h, y1)), "east": ((x1 + h, y0), (x1 + h, y1))}
    return [_wall(f"{prefix}{side}", a, b, thick, high) for side, (a, b) in sides.items()
            if side not in skip]


def _find_place(rng: np.random.Generator, area: tuple[float, ...], reach_m: float,
                fits: Callable[[tuple[float, float]], bool]) -> tuple[float, float] | None:
    """A centre drawn uniformly ``reach_m`` inside the area (x0, y0, x1, y1) that ``fits``,
    in at most PLACE_TRIES draws; None if none did (or the area is too small)."""
    x0, y0, x1, y1 = area
    if x1 - x0 <= 2 * reach_m or y1 - y0 <= 2 * reach_m:
        return None
    for _ in range(PLACE_TRIES):
        c = (rng.uniform(x0 + reach_m, x1 - reach_m), rng.uniform(y0 + reach_m, y1 - reach_m))
        if fits(c):
            return c
    return None


def _box(name: str, c: tuple[float, float], sx: float, sy: float, height: float,
         yaw: float) -> dict:
    return {"name": name, "center": [round(c[0], 4), round(c[1], 4)],
            "size_m": [round(sx, 3), round(sy, 3), round(height, 3)], "yaw_rad": round(yaw, 4)}


def _grown_clear(c: tuple[float, float], size: tuple[float, float], yaw: float,
                 passage_m: float, others: list[np.ndarray]) -> bool:
    """Whether the box at ``c`` grown by ``passage_m`` on each side misses ``others`` (a
    polygon whose bounding box misses the grown box's misses it)."""
    grown = rectangle_corners(c, (size[0] + 2 * passage_m, size[1] + 2 * passage_m), yaw)
    if not others:
        return True
    polys = np.asarray(others, dtype=float)
    lo, hi = grown.min(axis=0), grown.max(axis=0)
    near = np.all((polys.min(axis=1) <= hi) & (polys.max(axis=1) >= lo), axis=1)
    return all(convex_overlap_depth(grown, other) <= 0 for other in polys[near])


def _place_boxes(rng: np.random.Generator, count: int, areas: list[tuple[float, ...]],
                 keep_clear: list[np.ndarray], passage_m: float) -> list[dict]:
    """Up to ``count`` boxes inside the areas (x0, y0, x1, y1), each ``passage_m`` from
    the area's walls, from every polygon in ``keep_clear`` and from each other."""
    placed: list[np.ndarray] = []
    boxes: list[dict] = []
    for k in range(count):
        sx, sy = rng.uniform(0.3, 1.0, 2)
        height = rng.uniform(0.4, 1.0)
        yaw = rng.uniform(0.0, math.pi / 2) if rng.uniform() < 0.5 else 0.0
        area = areas[int(rng.integers(len(areas)))]
        reach = 0.5 * math.hypot(sx, sy) + passage_m  # the box's far corner, and the gap
        fits = functools.partial(_grown_clear, size=(sx, sy), yaw=yaw, passage_m=passage_m,
                                 others=placed + keep_clear)
        c = _find_place(rng, area, reach, fits)
        if c is not None:
            placed.append(rectangle_corners(c, (sx, sy), yaw))
            boxes.append(_box(f"box_{k}", c, sx, sy, height, yaw))
    return boxes


def _one_room(spec: GenSpec, rng: np.random.Generator) -> dict:
    w, d = spec.size_m or (rng.uniform(6.0, 12.0), rng.uniform(4.0, 7.0))
    w, d = round(float(w), 2), round(float(d), 2)
    count = spec.boxes if spec.boxes is not None else int(rng.integers(0, 4))
    x0, y0, x1, y1 = -w / 2, -d / 2, w / 2, d / 2
    boxes = _place_boxes(rng, count, [(x0, y0, x1, y1)], [], spec.passage_m)
    return {"name": spec.name, "description": f"generated: {w} x {d} m, {len(boxes)} boxes",
            "rooms": [{"name": "room", "center": [0.0, 0.0], "size_m": [w, d]}],
            "walls": _box_walls(x0, y0, x1, y1, 0.08, 1.0, ""), "boxes": boxes,
            "start": _start(x0, y0, x1, y1, 0.0)}


def _two_rooms(spec: GenSpec, rng: np.random.Generator) -> dict:
    w = float(spec.size_m[0]) if spec.size_m else rng.uniform(6.0, 10.0)
    da = float(spec.size_m[1]) if spec.size_m else rng.uniform(3.5, 5.0)
    db = rng.uniform(3.5, 5.0)
    w, da, db = round(w, 2), round(da, 2), round(float(db), 2)
    door_w = _door_width(rng)
    door_x = round(float(rng.uniform(-w / 2 + 1.0 + door_w / 2, w / 2 - 1.0 - door_w / 2)), 3)
    count = spec.boxes if spec.boxes is not None else int(rng.integers(0, 4))
    thick, high, gap = 0.2, 2.4, 0.2                 # the shared wall spans y in [-0.2, 0]
    a = (-w / 2, -gap - da, w / 2, -gap)
    b = (-w / 2, 0.0, w / 2, db)
    walls = _box_walls(*a, thick, high, "a_", skip=("north",))
    walls += _box_walls(*b, thick, high, "b_", skip=("south",))
    walls += _door_wall("shared_", w / 2 + thick, -gap / 2, door_x, door_w, gap, high)
    patches, clear = _door_patches(door_x, a[1], b[3])
    clear.insert(0, _door_clear(door_x, -gap / 2, door_w))
    clear += _centres_clear((a, b))
    boxes = _place_boxes(rng, count, [a, b], clear, spec.passage_m)
    return {"name": spec.name, "description": f"generated: rooms {w} x {da} and {w} x {db} m, "
                                               f"a {door_w} m door, {len(boxes)} boxes",
            "rooms": [{"name": "A", "center": [0.0, round(-gap - da / 2, 4)], "size_m": [w, da]},
                      {"name": "B", "center": [0.0, round(db / 2, 4)], "size_m": [w, db]}],
            "walls": walls, "boxes": boxes, "patches": patches,
            "doors": [{"name": "a_b", "center": [door_x, -gap / 2], "width_m": door_w}],
            "start": _start(*a, math.pi / 2)}


def _centres_clear(rooms: tuple[tuple[float, ...], ...]) -> list[np.ndarray]:
    """The room centres, where the door task's robot must arrive (and turns on the spot)."""
    return [rectangle_corners(((x0 + x1) / 2, (y0 + y1) / 2), (0.01, 0.01), 0.0)
            for x0, y0, x1, y1 in rooms]


def _door_width(rng: np.random.Generator) -> float:
    return round(float(rng.uniform(0.9, 1.3)), 3)


def _door_wall(prefix: str, half_m: float, y: float, door_x: float, door_w: float,
               thick: float, high: float) -> list[dict]:
    """The two pieces of a wall along x in [-half_m, half_m] at ``y`` either side of a door."""
    left, right = door_x - door_w / 2, door_x + door_w / 2
    return [_wall(f"{prefix}west", (-half_m, y), (left, y), thick, high),
            _wall(f"{prefix}east", (right, y), (half_m, y), thick, high)]


def _door_clear(door_x: float, y: float, door_w: float) -> np.ndarray:
    """Where no box may stand at a door: 1.5 m round the opening."""
    return rectangle_corners((door_x, y), (door_w + 3.0, 3.0), 0.0)


def _door_patches(door_x: float, red_y: float, green_y: float
                  ) -> tuple[list[dict], list[np.ndarray]]:
    """The door task's red and green patches on the wall faces at ``red_y`` (room A's far
    wall) and ``green_y`` (room B's), in line with the door; and where boxes keep off."""
    patches = [{"name": "red", "rgb": [1.0, 0.0, 0.0], "center": [door_x, red_y - 0.007, 1.0],
                "size_m": [0.8, 0.1, 0.8]},
               {"name": "green", "rgb": [0.0, 1.0, 0.0],
                "center": [door_x, green_y + 0.007, 1.0], "size_m": [0.8, 0.1, 0.8]}]
    clear = [rectangle_corners((door_x, y), (2.5, 2.5), 0.0) for y in (red_y, green_y)]
    return patches, clear


def _start(x0: float, y0: float, x1: float, y1: float, yaw: float) -> dict:
    return {"region_min": [round(x0 + 0.5, 4), round(y0 + 0.5, 4)],
            "region_max": [round(x1 - 0.5, 4), round(y1 - 0.5, 4)],
            "pose": [round((x0 + x1) / 2, 4), round((y0 + y1) / 2, 4), round(yaw, 4)],
            "clearance_m": 0.5}


def _clear_of_boxes(doc: dict, x: float, y: float, half_m: float = 0.6) -> bool:
    square = rectangle_corners((x, y), (2 * half_m, 2 * half_m), 0.0)
    return not any(convex_overlap_depth(square, rectangle_corners(
        b["center"], b["size_m"][:2], b["yaw_rad"])) > 0 for b in doc["boxes"])


def generate(spec: GenSpec) -> dict:
    """The world document of ``spec`` (same spec, same document)."""
    rng = stream(spec.seed, "world")
    if spec.regime:
        from shared.world_regimes import build  # it builds on the helpers here
        return build(spec, rng)
    doc = _one_room(spec, rng) if spec.rooms == 1 else _two_rooms(spec, rng)
    start = doc["start"]
    if not _clear_of_boxes(doc, *start["pose"][:2]):  # a box on the default pose:
        lo, hi = start["region_min"], start["region_max"]  # the first free corner instead
        corners = [(lo[0], lo[1]), (hi[0], lo[1]), (lo[0], hi[1]), (hi[0], hi[1])]
        free = [c for c in corners if _clear_of_boxes(doc, *c)]
        start["pose"][:2] = list(free[0] if free else corners[0])
    return doc


def parse_name(name: str) -> GenSpec | None:
    """The spec a generated world's name stands for (``gen:42``), or None for other names."""
    prefix, sep, seed = str(name).partition(":")
    if not sep or prefix not in PREFIXES:
        return None
    if not seed.isdigit():
        raise ConfigError(f"world {name!r}: the seed after '{prefix}:' must be a whole number "
                          f"(e.g. {prefix}:42)")
    rooms, regime = PREFIXES[prefix]
    return GenSpec(seed=int(seed), rooms=rooms, regime=regime)


def expand_names(names: tuple[str, ...]) -> tuple[str, ...]:
    """World names with seed ranges spelled out: ``gen:1-3`` -> gen:1, gen:2, gen:3."""
    out: list[str] = []
    for name in names:
        prefix, sep, seeds = name.partition(":")
        if sep and prefix in PREFIXES and "-" in seeds:
            lo, _, hi = seeds.partition("-")
            if not (lo.isdigit() and hi.isdigit() and int(lo) <= int(hi)):
                raise ConfigError(f"world range {name!r}: write {prefix}:FIRST-LAST, e.g. "
                                  f"{prefix}:1-50")
            out += [f"{prefix}:{s}" for s in range(int(lo), int(hi) + 1)]
        else:
            out.append(name)
    return tuple(out)


def to_toml(doc: dict) -> str:
    """A world document as a world file, written by ``tomli-w`` (so every value, booleans
    included, comes out as TOML reads it back)."""
    return (f"# {doc['name']}: made by `zencomp world generate` (shared/world_gen.py)\n"
            + tomli_w.dumps(doc))
