"""A kinematic move that runs into a wall or a box, cut to what the world allows.

Pure geometry on one body and the obstacles near it (``(K, 4, 2)`` corners with their
edge normals): a move that would penetrate turns first, as far as it can (pushed out of
what the turn runs into, as a solver pushes a body out of a contact, or else turned only
as far as it fits), then translates up to the first contact, and what is left of the
translation slides along the surface it met (twice more at most: a corner).
"""

from __future__ import annotations

import math

import numpy as np

from services.sim.contact import first_contact, separation, way_out
from shared.robot import RobotConfig

SKIN_M = 1e-4  # a stopped body rests this far from the surface it met
CONTACT_MARGIN_M = 1e-3  # closer than this to an obstacle is touching it
SLIDES = 3  # translations per tick: the move, then along one surface, then another
TURN_HALVINGS = 12  # a blocked turn is cut to within 2**-12 of itself
Near = tuple[np.ndarray, np.ndarray]  # obstacles (K, 4, 2) and their edge normals


def body_corners(robot: RobotConfig, x: float, y: float, yaw: float) -> np.ndarray:
    """The footprint's corners ``(4, 2)`` at (x, y, yaw), counter-clockwise (the
    arithmetic of RobotConfig.footprint, in plain floats)."""
    c, s = math.cos(yaw), math.sin(yaw)
    cx, cy = x + c * robot.body_offset_x_m, y + s * robot.body_offset_x_m
    hx, hy = robot.length_m / 2.0, robot.width_m / 2.0
    ax, ay, bx, by = hx * c, hx * s, hy * s, hy * c  # the half-length and half-width
    return np.array([[cx + ax - bx, cy + ay + by], [cx - ax - bx, cy - ay + by],
                     [cx - ax + bx, cy - ay - by], [cx + ax + bx, cy + ay - by]])


def blocked_move(robot: RobotConfig, start: tuple[float, float, float],
                 end: tuple[float, float, float], near: Near) -> tuple[float, float, float]:
    """Turn, pushed out of what the turn runs into as a solver pushes a body out of a
    contact (or, where that is blocked too, as far as the body can turn in place), then
    translate to the first contact and slide what is left along the surface met."""
    x0, y0, yaw0 = start
    move = np.array([end[0] - x0, end[1] - y0])
    yaw = end[2]
    if separation(body_corners(robot, x0, y0, yaw), *near).min() <= 0.0:
        pushed = pushed_out(robot, x0, y0, yaw, near)
        if pushed is not None:
            x0, y0 = pushed
        else:
            yaw = turn_in_place(robot, x0, y0, yaw0, yaw, near)
    body = body_corners(robot, x0, y0, yaw)
    at = np.array([x0, y0])
    for _ in range(SLIDES):
        length = math.hypot(move[0], move[1])
        if length < 1e-12:
            break
        impact = first_contact(body, near[0], move, near[1])
        if impact is None:
            at += move
            break
        done = max(0.0, impact.fraction - SKIN_M / length)
        at += done * move
        body = body + done * move
        rest = (1.0 - done) * move
        normal = np.array(impact.normal)
        into = float(rest @ normal)
        move = rest - min(into, 0.0) * normal
    return float(at[0]), float(at[1]), yaw


def pushed_out(robot: RobotConfig, x: float, y: float, yaw: float, near: Near
               ) -> tuple[float, float] | None:
    """Where the body turned to ``yaw`` at (x, y) overlaps nothing, moved out of each
    obstacle it is in along the shortest way (twice more for a corner); None if the
    way out ends inside something."""
    for _ in range(SLIDES):
        out = way_out(body_corners(robot, x, y, yaw), *near)
        if out is None:
            return x, y
        depth_m, (nx, ny) = out
        x, y = x + (depth_m + SKIN_M) * nx, y + (depth_m + SKIN_M) * ny
    return (x, y) if separation(body_corners(robot, x, y, yaw), *near).min() > 0.0 else None


def turn_in_place(robot: RobotConfig, x: float, y: float, yaw0: float, yaw1: float,
                  near: Near) -> float:
    """The furthest heading from ``yaw0`` toward ``yaw1`` the body can turn to in place."""
    free, blocked = 0.0, 1.0  # fractions of the turn
    for _ in range(TURN_HALVINGS):
        mid = 0.5 * (free + blocked)
        if separation(body_corners(robot, x, y, yaw0 + mid * (yaw1 - yaw0)), *near).min() > 0.0:
            free = mid
        else:
            blocked = mid
    return yaw0 + free * (yaw1 - yaw0)
