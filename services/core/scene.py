"""Builds a :class:`~shared.world.World` into a PyBullet client (static bodies only).

The simulator adds the robot on top of box bodies; the LiDAR builds the same
geometry in its own client as one static triangle mesh, which PyBullet ray-casts
about twice as fast as boxes with identical hits. PyBullet is imported here, once and
without its build-time banner; the simulator and the sensor models take it from here.
"""

from __future__ import annotations

import math
import os
import sys
from types import ModuleType
from typing import Self

import numpy as np

from shared.world import World


def _import_quietly() -> ModuleType:
    """``import pybullet`` with its C code's "pybullet build time" line kept off stderr."""
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 2)
            import pybullet
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    return pybullet


pb = _import_quietly()

WALL_RGBA = (0.85, 0.85, 0.8, 1.0)
BOX_RGBA = (0.6, 0.45, 0.25, 1.0)
FLOOR_RGBA = (0.35, 0.35, 0.38, 1.0)


def _quat(yaw_rad: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0))


def _static_box(client: int, center: tuple[float, float, float],
                half: tuple[float, float, float], yaw_rad: float,
                rgba: tuple[float, ...], collide: bool = True) -> int:
    col = (pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client)
           if collide else -1)
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba,
                               physicsClientId=client)
    return pb.createMultiBody(baseMass=0, baseCollisionShapeIndex=col,
                              baseVisualShapeIndex=vis, basePosition=center,
                              baseOrientation=_quat(yaw_rad), physicsClientId=client)


def build_scene(client: int, world: World, floor: bool = True) -> dict[int, str]:
    """Create floor, walls, boxes and patches; returns body id -> world name."""
    bodies: dict[int, str] = {}
    if floor:
        plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=(20.0, 20.0, 0.001),
                                   visualFramePosition=(0.0, 0.0, -0.001),
                                   rgbaColor=FLOOR_RGBA, physicsClientId=client)
        bodies[pb.createMultiBody(0, plane, vis, physicsClientId=client)] = "floor"
    for wall in world.walls:
        cx, cy = wall.center
        half = (wall.length_m / 2, wall.thickness_m / 2, wall.height_m / 2)
        body = _static_box(client, (cx, cy, wall.height_m / 2), half, wall.yaw_rad, WALL_RGBA)
        bodies[body] = f"walls.{wall.name}"
    for box in world.boxes:
        half = (box.size_m[0] / 2, box.size_m[1] / 2, box.size_m[2] / 2)
        body = _static_box(client, (*box.center, box.height_m / 2), half, box.yaw_rad, BOX_RGBA)
        bodies[body] = f"boxes.{box.name}"
    for patch in world.patches:
        half = tuple(s / 2 for s in patch.size_m)
        body = _static_box(client, patch.center, half, patch.yaw_rad, (*patch.rgb, 1.0),
                           collide=False)
        bodies[body] = f"patches.{patch.name}"
    return bodies


# the 12 triangles of a box whose corner k has offsets (k & 4, k & 2, k & 1) -> (x, y, z)
_BOX_FACES = ((0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
              (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3))


def _box_triangles(center: tuple[float, float, float], half: tuple[float, float, float],
                   yaw_rad: float) -> np.ndarray:
    signs = np.array([[(k >> 2) & 1, (k >> 1) & 1, k & 1] for k in range(8)]) * 2 - 1
    local = signs * np.asarray(half)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return local @ rot.T + np.asarray(center)


def build_mesh_scene(client: int, world: World, floor: bool = True) -> int:
    """All walls and boxes (and a 40 x 40 m floor) as one static mesh; returns its body."""
    vertices: list[np.ndarray] = []
    indices: list[int] = []
    solids = [((*w.center, w.height_m / 2), (w.length_m / 2, w.thickness_m / 2,
                                             w.height_m / 2), w.yaw_rad) for w in world.walls]
    solids += [((*b.center, b.height_m / 2), tuple(v / 2 for v in b.size_m), b.yaw_rad)
               for b in world.boxes]
    for center, half, yaw in solids:
        base = 8 * len(vertices)
        vertices.append(_box_triangles(center, half, yaw))
        indices.extend(base + i for face in _BOX_FACES for i in face)
    if floor:
        base = 8 * len(vertices)
        quad = np.array([[-20, -20, 0], [20, -20, 0], [20, 20, 0], [-20, 20, 0]] * 2, float)
        vertices.append(quad)
        indices.extend(base + i for i in (0, 1, 2, 0, 2, 3))
    col = pb.createCollisionShape(pb.GEOM_MESH, vertices=np.vstack(vertices).tolist(),
                                  indices=indices, flags=pb.GEOM_FORCE_CONCAVE_TRIMESH,
                                  physicsClientId=client)
    return pb.createMultiBody(baseMass=0, baseCollisionShapeIndex=col, physicsClientId=client)


class OwnClient:
    """A DIRECT PyBullet client that belongs to one sensor model; closed with it."""

    def __init__(self) -> None:
        self.client = pb.connect(pb.DIRECT)

    def close(self) -> None:
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
