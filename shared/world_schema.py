"""Parsing and validating world TOML tables into :mod:`shared.world` objects.

Each check raises :class:`WorldError` naming the file, the key and the fix,
e.g. ``worlds/box1.toml: boxes[0].sise_m: unknown key; did you mean 'size_m'?``.
"""

from __future__ import annotations

import difflib
import math
from pathlib import Path
from typing import Any

import numpy as np

from shared.geometry import Pose2D, convex_overlap_depth, rectangle_corners
from shared.robot import RobotConfig
from shared.world import (
    OVERLAP_TOLERANCE_M,
    Box,
    Door,
    Patch,
    Room,
    StartRegion,
    Wall,
    World,
    WorldError,
)

TOP_KEYS = {"name", "description", "walls", "boxes", "patches", "doors", "rooms", "start"}
TABLE_KEYS = {
    "walls": {"name": True, "from": True, "to": True, "thickness_m": True, "height_m": True},
    "boxes": {"name": True, "center": True, "size_m": True, "yaw_rad": False},
    "patches": {"name": True, "rgb": True, "center": True, "size_m": True, "yaw_rad": False},
    "doors": {"name": True, "center": True, "width_m": True, "yaw_rad": False},
    "rooms": {"name": True, "center": True, "size_m": True, "yaw_rad": False},
    "start": {"region_min": True, "region_max": True, "pose": True, "clearance_m": False},
}
# the body reaches 0.349 m from the base frame; rounded up to the millimetre
ROBOT_RADIUS_M = math.ceil(RobotConfig().circumscribed_radius_m * 1000) / 1000


class _Ctx:
    """Where we are in the file, for error messages."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def fail(self, where: str, problem: str, fix: str) -> WorldError:
        return WorldError(f"{self.path}: {where}: {problem}; fix: {fix}")

    def check_keys(self, where: str, table: Any, spec: dict[str, bool]) -> dict[str, Any]:
        if not isinstance(table, dict):
            raise self.fail(where, f"must be a table, got {type(table).__name__}",
                            "write it as [[...]] / [...] with key = value lines")
        for key in table:
            if key not in spec:
                hint = difflib.get_close_matches(key, list(spec), n=1)
                raise self.fail(f"{where}.{key}", "unknown key",
                                f"did you mean {hint[0]!r}?" if hint
                                else f"use one of {', '.join(sorted(spec))}")
        for key, required in spec.items():
            if required and key not in table:
                raise self.fail(f"{where}.{key}", "missing", f"add {key} = ...")
        return table

    def number(self, where: str, value: Any, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float) \
                or not math.isfinite(value):
            raise self.fail(where, f"must be a finite number, got {value!r}", "write a number")
        if positive and value <= 0:
            raise self.fail(where, f"must be > 0, got {value}", "give a positive size in metres")
        return float(value)

    def vector(self, where: str, value: Any, n: int, positive: bool = False) -> tuple:
        if not isinstance(value, list) or len(value) != n:
            raise self.fail(where, f"must be a list of {n} numbers, got {value!r}",
                            f"write [{', '.join(['0.0'] * n)}]")
        return tuple(self.number(f"{where}[{i}]", v, positive) for i, v in enumerate(value))


def _items(ctx: _Ctx, data: dict, section: str) -> list[tuple[str, dict]]:
    tables = data.get(section, [])
    if not isinstance(tables, list):
        raise ctx.fail(section, "must be an array of tables", f"write [[{section}]] blocks")
    items = [(f"{section}[{i}]", ctx.check_keys(f"{section}[{i}]", t, TABLE_KEYS[section]))
             for i, t in enumerate(tables)]
    seen: set[str] = set()
    for where, t in items:
        if not isinstance(t["name"], str) or not t["name"]:
            raise ctx.fail(f"{where}.name", "must be a non-empty string", 'write name = "..."')
        if t["name"] in seen:
            raise ctx.fail(f"{where}.name", f"duplicate name {t['name']!r}", "rename one")
        seen.add(t["name"])
    return items


def _parse_walls(ctx: _Ctx, data: dict) -> tuple[Wall, ...]:
    walls = []
    for where, t in _items(ctx, data, "walls"):
        wall = Wall(t["name"], ctx.vector(f"{where}.from", t["from"], 2),
                    ctx.vector(f"{where}.to", t["to"], 2),
                    ctx.number(f"{where}.thickness_m", t["thickness_m"], positive=True),
                    ctx.number(f"{where}.height_m", t["height_m"], positive=True))
        if wall.length_m < 0.01:
            raise ctx.fail(f"{where}.to", f"wall is {wall.length_m:.3f} m long (degenerate)",
                           "make from and to at least 1 cm apart")
        walls.append(wall)
    return tuple(walls)


def _parse_shapes(ctx: _Ctx, data: dict) -> tuple[tuple, tuple, tuple, tuple]:
    boxes = tuple(Box(t["name"], ctx.vector(f"{w}.center", t["center"], 2),
                      ctx.vector(f"{w}.size_m", t["size_m"], 3, positive=True),
                      ctx.number(f"{w}.yaw_rad", t.get("yaw_rad", 0.0)))
                  for w, t in _items(ctx, data, "boxes"))
    patches = []
    for w, t in _items(ctx, data, "patches"):
        rgb = ctx.vector(f"{w}.rgb", t["rgb"], 3)
        if not all(0.0 <= c <= 1.0 for c in rgb):
            raise ctx.fail(f"{w}.rgb", f"components must be in [0, 1], got {rgb}",
                           "write e.g. [1.0, 0.0, 0.0] for red")
        patches.append(Patch(t["name"], rgb, ctx.vector(f"{w}.center", t["center"], 3),
                             ctx.vector(f"{w}.size_m", t["size_m"], 3, positive=True),
                             ctx.number(f"{w}.yaw_rad", t.get("yaw_rad", 0.0))))
    doors = tuple(Door(t["name"], ctx.vector(f"{w}.center", t["center"], 2),
                       ctx.number(f"{w}.width_m", t["width_m"], positive=True),
                       ctx.number(f"{w}.yaw_rad", t.get("yaw_rad", 0.0)))
                  for w, t in _items(ctx, data, "doors"))
    rooms = tuple(Room(t["name"], ctx.vector(f"{w}.center", t["center"], 2),
                       ctx.vector(f"{w}.size_m", t["size_m"], 2, positive=True),
                       ctx.number(f"{w}.yaw_rad", t.get("yaw_rad", 0.0)))
                  for w, t in _items(ctx, data, "rooms"))
    if not rooms:
        raise ctx.fail("rooms", "no room given", "add a [[rooms]] block with the interior "
                                                 "rectangle")
    return boxes, tuple(patches), doors, rooms


def _parse_start(ctx: _Ctx, data: dict) -> StartRegion:
    if "start" not in data:
        raise ctx.fail("start", "missing", "add a [start] table with region_min, region_max, "
                                           "pose")
    t = ctx.check_keys("start", data["start"], TABLE_KEYS["start"])
    lo = ctx.vector("start.region_min", t["region_min"], 2)
    hi = ctx.vector("start.region_max", t["region_max"], 2)
    if not (lo[0] < hi[0] and lo[1] < hi[1]):
        raise ctx.fail("start.region_max", f"region {lo}..{hi} is empty",
                       "make region_max larger than region_min in x and y")
    clearance = ctx.number("start.clearance_m", t.get("clearance_m", 0.5), positive=True)
    if clearance < ROBOT_RADIUS_M:
        raise ctx.fail("start.clearance_m", f"{clearance} m would let the robot start inside "
                       "an obstacle", f"use at least {ROBOT_RADIUS_M} m")
    pose = Pose2D.from_xyt(ctx.vector("start.pose", t["pose"], 3))
    return StartRegion(lo, hi, pose, clearance)


def _check_layout(ctx: _Ctx, world: World) -> None:
    """Boxes may not overlap anything solid; doors must be open; starts must be free."""
    solids = world.obstacles()
    for i, box in enumerate(world.boxes):
        for name, poly in solids:
            if name != f"boxes.{box.name}" and \
                    convex_overlap_depth(box.footprint(), poly) > OVERLAP_TOLERANCE_M:
                raise ctx.fail(f"boxes[{i}] ({box.name})", f"overlaps {name}",
                               "move the box or shrink size_m")
    for i, door in enumerate(world.doors):
        gap = rectangle_corners(door.center, (door.width_m - 0.02, 0.01), door.yaw_rad)
        for name, poly in solids:
            if convex_overlap_depth(gap, poly) > OVERLAP_TOLERANCE_M:
                raise ctx.fail(f"doors[{i}] ({door.name})", f"is blocked by {name}",
                               "leave a gap in the wall at the door")
    pose = world.start.pose
    clearance = float(world.clearance(np.array([[pose.x, pose.y]]))[0])
    if clearance < ROBOT_RADIUS_M:
        where = "inside an obstacle" if clearance == 0 else f"{clearance:.2f} m from an obstacle"
        raise ctx.fail("start.pose", f"({pose.x}, {pose.y}) is {where}",
                       f"pick a pose at least {ROBOT_RADIUS_M} m from walls and boxes")
    lo, hi = world.start.region_min, world.start.region_max
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], 41), np.linspace(lo[1], hi[1], 41))
    grid = np.column_stack([gx.ravel(), gy.ravel()])
    if not np.any(world.clearance(grid) >= world.start.clearance_m):
        raise ctx.fail("start.region_min", f"no point of the region is "
                       f"{world.start.clearance_m} m from every wall and box",
                       "move the region into free floor or lower clearance_m")


def parse_world(data: dict, path: Path) -> World:
    """Validate a decoded TOML document and build the :class:`World`."""
    ctx = _Ctx(path)
    ctx.check_keys("(top level)", data, {k: k in ("name", "rooms", "start") for k in TOP_KEYS})
    walls = _parse_walls(ctx, data)
    boxes, patches, doors, rooms = _parse_shapes(ctx, data)
    world = World(name=str(data["name"]), description=str(data.get("description", "")),
                  source=path, walls=walls, boxes=boxes, patches=patches, doors=doors,
                  rooms=rooms, start=_parse_start(ctx, data))
    _check_layout(ctx, world)
    return world
