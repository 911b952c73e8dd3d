"""Open plans and rooms in a row: the ``l``, ``u`` and ``doors3`` regimes.

Their distributions are documented in :mod:`shared.world_regimes`, which builds every
regime; the small drawing helpers the regimes share live here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from shared.config import ConfigError
from shared.world_gen import (
    GenSpec,
    _box_walls,
    _centres_clear,
    _door_clear,
    _door_patches,
    _door_wall,
    _door_width,
    _place_boxes,
    _start,
    _wall,
)

THIN_M, LOW_M = 0.08, 1.0          # one-room walls, as in gen:S
Range = tuple[float, float]


def _check_ranges(config: object) -> None:
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if isinstance(value, tuple) and not 0 <= value[0] <= value[1]:
            raise ConfigError(f"{type(config).__name__}.{f.name} {value}: need 0 <= low <= high")


def _draw(rng: np.random.Generator, span: Range, digits: int = 2) -> float:
    return round(float(rng.uniform(*span)), digits)


def _count(spec: GenSpec, rng: np.random.Generator, span: tuple[int, int]) -> int:
    return spec.boxes if spec.boxes is not None else int(rng.integers(span[0], span[1] + 1))


def _size(spec: GenSpec, rng: np.random.Generator, width: Range, depth: Range
          ) -> tuple[float, float]:
    if spec.size_m is not None:
        return round(float(spec.size_m[0]), 2), round(float(spec.size_m[1]), 2)
    return _draw(rng, width), _draw(rng, depth)


def _room(name: str, x0: float, y0: float, x1: float, y1: float) -> dict:
    return {"name": name, "center": [round((x0 + x1) / 2, 4), round((y0 + y1) / 2, 4)],
            "size_m": [round(x1 - x0, 4), round(y1 - y0, 4)]}


@dataclass(frozen=True)
class PlanConfig:
    """The ``l`` and ``u`` plans' distributions (arms on the base's north side)."""

    l_width_m: Range = (7.0, 12.0)
    l_depth_m: Range = (3.0, 5.0)
    l_arm_depth_m: Range = (3.0, 6.0)
    u_width_m: Range = (8.0, 12.0)
    u_depth_m: Range = (2.5, 4.5)
    u_arm_depth_m: Range = (2.5, 5.0)
    arm_min_m: float = 2.5          # narrowest arm
    l_rest_m: float = 3.0           # an L's base reaches this far beyond its arm
    u_between_m: float = 1.5        # a U's arms stand this far apart
    boxes: tuple[int, int] = (0, 3)

    __post_init__ = _check_ranges


@dataclass(frozen=True)
class Doors3Config:
    """The ``doors3`` regime's distributions."""

    width_m: Range = (6.0, 10.0)
    depth_m: Range = (3.5, 5.0)
    thickness_m: Range = (0.1, 0.2)
    height_m: float = 2.4
    boxes: tuple[int, int] = (0, 3)

    __post_init__ = _check_ranges


def _outline_walls(points: list[tuple[float, float]], thick: float, high: float) -> list[dict]:
    """Walls just outside a counter-clockwise rectilinear outline, closed at every corner
    (a convex corner's square is covered by both walls running on past it)."""
    pts = np.asarray(points, dtype=float)
    walls = []
    for i in range(len(pts)):
        prev, a, b, nxt = pts[i - 1], pts[i], pts[(i + 1) % len(pts)], pts[(i + 2) % len(pts)]
        u = (b - a) / np.linalg.norm(b - a)
        out = np.array([u[1], -u[0]]) * thick / 2  # right of travel: outside the outline
        start = a - u * (thick if _left_turn(prev, a, b) else 0.0) + out
        end = b + u * (thick if _left_turn(a, b, nxt) else 0.0) + out
        walls.append(_wall(f"outline_{i}", (float(start[0]), float(start[1])),
                           (float(end[0]), float(end[1])), thick, high))
    return walls


def _left_turn(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> bool:
    """Whether p -> q -> r turns left (a convex corner of a counter-clockwise outline)."""
    (ux, uy), (vx, vy) = q - p, r - q
    return float(ux * vy - uy * vx) > 0


def _l_plan(spec: GenSpec, rng: np.random.Generator, cfg: PlanConfig) -> dict:
    w, da = _size(spec, rng, cfg.l_width_m, cfg.l_depth_m)
    if w < cfg.arm_min_m + cfg.l_rest_m:
        raise ConfigError(f"{spec.name}: an L's base needs {cfg.arm_min_m + cfg.l_rest_m} m")
    arm_w = _draw(rng, (cfg.arm_min_m, w - cfg.l_rest_m))
    db = _draw(rng, cfg.l_arm_depth_m)
    east = bool(rng.uniform() < 0.5)
    x0, y0, x1, ya = -w / 2, -da / 2, w / 2, da / 2
    yb = ya + db
    if east:
        ax = x1 - arm_w
        arm = (ax, ya, x1, yb)
        outline = [(x0, y0), (x1, y0), (x1, yb), (ax, yb), (ax, ya), (x0, ya)]
    else:
        ax = x0 + arm_w
        arm = (x0, ya, ax, yb)
        outline = [(x0, y0), (x1, y0), (x1, ya), (ax, ya), (ax, yb), (x0, yb)]
    rects = {"base": (x0, y0, x1, ya), "arm": arm}
    return _plan(spec, rng, cfg, rects, outline,
                 f"an L: base {w} x {da} m, {'east' if east else 'west'} arm {arm_w} x {db} m")


def _u_plan(spec: GenSpec, rng: np.random.Generator, cfg: PlanConfig) -> dict:
    w, da = _size(spec, rng, cfg.u_width_m, cfg.u_depth_m)
    widest = (w - cfg.u_between_m) / 2
    if widest < cfg.arm_min_m:
        raise ConfigError(f"{spec.name}: a U's base needs {2 * cfg.arm_min_m + cfg.u_between_m} m")
    wb, wc = _draw(rng, (cfg.arm_min_m, widest)), _draw(rng, (cfg.arm_min_m, widest))
    db, dc = _draw(rng, cfg.u_arm_depth_m), _draw(rng, cfg.u_arm_depth_m)
    x0, y0, x1, ya = -w / 2, -da / 2, w / 2, da / 2
    xb, xc = x0 + wb, x1 - wc
    rects = {"base": (x0, y0, x1, ya), "west_arm": (x0, ya, xb, ya + db),
             "east_arm": (xc, ya, x1, ya + dc)}
    outline = [(x0, y0), (x1, y0), (x1, ya + dc), (xc, ya + dc), (xc, ya), (xb, ya),
               (xb, ya + db), (x0, ya + db)]
    return _plan(spec, rng, cfg, rects, outline,
                 f"a U: base {w} x {da} m, arms {wb} x {db} and {wc} x {dc} m")


def _plan(spec: GenSpec, rng: np.random.Generator, cfg: PlanConfig,
          rects: dict[str, tuple[float, ...]], outline: list, what: str) -> dict:
    """An open plan: its rectangles as rooms, walls on the outline, boxes in the rooms."""
    boxes = _place_boxes(rng, _count(spec, rng, cfg.boxes), list(rects.values()), [],
                         spec.passage_m)
    return {"name": spec.name, "description": f"generated open plan, {what}; {len(boxes)} boxes",
            "rooms": [_room(name, *r) for name, r in rects.items()],
            "walls": _outline_walls(outline, THIN_M, LOW_M), "boxes": boxes,
            "start": _start(*rects["base"], 0.0)}


def _door_x(rng: np.random.Generator, w: float, door_w: float, avoid: Range) -> float:
    """A door's centre uniform along a wall ``w`` wide, 1 m from its ends, off ``avoid``."""
    lo, hi = -w / 2 + 1.0 + door_w / 2, w / 2 - 1.0 - door_w / 2
    pieces = [(lo, min(hi, avoid[0])), (max(lo, avoid[1]), hi)]
    lengths = [max(0.0, b - a) for a, b in pieces]
    u = float(rng.uniform(0.0, sum(lengths)))
    a, _ = pieces[0] if u < lengths[0] else pieces[1]
    return round(a + (u if u < lengths[0] else u - lengths[0]), 3)


def _three_rooms(spec: GenSpec, rng: np.random.Generator, cfg: Doors3Config) -> dict:
    w, da = _size(spec, rng, cfg.width_m, cfg.depth_m)
    db, dc = _draw(rng, cfg.depth_m), _draw(rng, cfg.depth_m)
    t, high = _draw(rng, cfg.thickness_m, 3), cfg.height_m
    ab_w = _door_width(rng)
    ab_x = _door_x(rng, w, ab_w, (0.0, 0.0))
    bc_w = _door_width(rng)
    keep = bc_w / 2 + 0.5  # B's patch is 0.8 m wide: 0.1 m to spare
    bc_x = _door_x(rng, w, bc_w, (ab_x - keep, ab_x + keep))
    a, b, c = ((-w / 2, -t - da, w / 2, -t), (-w / 2, 0.0, w / 2, db),
               (-w / 2, db + t, w / 2, db + t + dc))
    walls = (_box_walls(*a, t, high, "a_", skip=("north",))
             + _box_walls(*b, t, high, "b_", skip=("north", "south"))
             + _box_walls(*c, t, high, "c_", skip=("south",))
             + _door_wall("ab_", w / 2 + t, -t / 2, ab_x, ab_w, t, high)
             + _door_wall("bc_", w / 2 + t, db + t / 2, bc_x, bc_w, t, high))
    patches, clear = _door_patches(ab_x, a[1], b[3])
    clear += [_door_clear(ab_x, -t / 2, ab_w), _door_clear(bc_x, db + t / 2, bc_w),
              *_centres_clear((a, b, c))]
    boxes = _place_boxes(rng, _count(spec, rng, cfg.boxes), [a, b, c], clear, spec.passage_m)
    return {"name": spec.name,
            "description": f"generated: rooms {w} x {da}, {db} and {dc} m in a row, doors "
                           f"{ab_w} and {bc_w} m, {len(boxes)} boxes",
            "rooms": [_room(name, *r) for name, r in zip("ABC", (a, b, c), strict=True)],
            "walls": walls, "boxes": boxes, "patches": patches,
            "doors": [{"name": "a_b", "center": [ab_x, round(-t / 2, 4)], "width_m": ab_w},
                      {"name": "b_c", "center": [bc_x, round(db + t / 2, 4)], "width_m": bc_w}],
            "start": _start(*a, math.pi / 2)}
