"""Builds a :class:`~shared.world.World` into a PyBullet client (static bodies only).

The simulator adds the robot on top; the LiDAR builds the same scene in its own
client and casts rays into it.
"""

from __future__ import annotations

import math

import pybullet as pb

from shared.world import World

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
