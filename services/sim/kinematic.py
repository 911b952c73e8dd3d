"""The kinematic engine: the base's own model integrated exactly, contacts by geometry.

No physics solver. Each physics step moves the body exactly as the base's setpoint says
(the limits and ramps of :class:`services.sim.omni_base.OmniBase`, heading at mid-step,
as the PyBullet engine commands its joint motors), and each tick's move is checked
against the world's walls and boxes as the footprint's exact overlap with convex
polygons (:mod:`services.sim.contact`). A move that would penetrate turns first, as far
as it can, then translates up to the first contact, and what is left of the translation
slides along the surface it met (twice more at most: a corner). A body pressed into a
wall stays at it, a skin's width away; a contact counts when the body comes within the
contact margin of an obstacle, as PyBullet's contact points do.
"""

from __future__ import annotations

import math

import numpy as np

from services.sim.contact import first_contact, separation, way_out
from services.sim.drive import DrivenRobot, SimConfig
from shared.geometry import Pose2D, points_polygon_distance, points_polygons_distance, wrap_angle
from shared.robot import RobotConfig, RobotState, Twist
from shared.world import World

SKIN_M = 1e-4  # a stopped body rests this far from the surface it met
CONTACT_MARGIN_M = 1e-3  # closer than this to an obstacle is touching it
SLIDES = 3  # translations per tick: the move, then along one surface, then another
TURN_HALVINGS = 12  # a blocked turn is cut to within 2**-12 of itself
NEAR_SLACK_M = 0.05  # obstacles this much beyond the tick's reach are checked too


class Contacts:
    """A world's walls and boxes against one moving body: how far each tick's move may go,
    and when a contact begins. Keeps how far the body may go unchecked, whether it is
    touching something, and how many contacts have begun."""

    def __init__(self, world: World, robot: RobotConfig) -> None:
        self.robot = robot
        self.obstacles = np.array([poly for _, poly in world.obstacles()],
                                  dtype=float).reshape(-1, 4, 2)
        self.reach_m = robot.circumscribed_radius_m
        self.free_m, self.travel_m = -1.0, 0.0  # how far the body may go unchecked
        self.touching = False
        self.count = 0

    def body(self, x: float, y: float, yaw: float) -> np.ndarray:
        return self.robot.footprint(Pose2D(x, y, yaw))

    def resolve(self, start: tuple[float, float, float], end: tuple[float, float, float]):
        """The tick's move from ``start`` to ``end`` as far as the world lets it:
        (the pose reached, whether it was cut, where a contact began or None)."""
        step_m = math.hypot(end[0] - start[0], end[1] - start[1])
        if self.travel_m + step_m < self.free_m:  # nothing within reach: no check
            self.travel_m += step_m
            self.touching = False
            return end, False, None
        near = self.near(start, step_m)
        pose, cut = end, False
        if len(near) and separation(self.body(*end), near).min() <= 0.0:
            pose, cut = self.blocked(start, end, near), True
        self.travel_m = math.hypot(pose[0] - start[0], pose[1] - start[1])
        return pose, cut, self.contact(pose, near)

    def near(self, start: tuple[float, float, float], step_m: float) -> np.ndarray:
        """The obstacles the body could reach this tick; sets how far it may go unchecked."""
        if not len(self.obstacles):
            self.free_m = math.inf
            return self.obstacles
        dist = points_polygons_distance(np.array([start[:2]]), self.obstacles)[:, 0]
        self.free_m = float(dist.min()) - self.reach_m - CONTACT_MARGIN_M
        return self.obstacles[dist <= self.reach_m + step_m + NEAR_SLACK_M]
    def blocked(self, start, end, near: np.ndarray) -> tuple[float, float, float]:
        """Turn, pushed out of what the turn runs into as a solver pushes a body out of a
        contact (or, where that is blocked too, as far as the body can turn in place), then
        translate to the first contact and slide what is left along the surface met."""
        x0, y0, yaw0 = start
        move = np.array([end[0] - x0, end[1] - y0])
        yaw = end[2]
        if separation(self.body(x0, y0, yaw), near).min() <= 0.0:
            pushed = self.pushed_out(x0, y0, yaw, near)
            if pushed is not None:
                x0, y0 = pushed
            else:
                yaw = self.turn_in_place(x0, y0, yaw0, yaw, near)
        body = self.body(x0, y0, yaw)
        at = np.array([x0, y0])
        for _ in range(SLIDES):
            length = math.hypot(move[0], move[1])
            if length < 1e-12:
                break
            impact = first_contact(body, near, move)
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

    def pushed_out(self, x: float, y: float, yaw: float, near: np.ndarray
                    ) -> tuple[float, float] | None:
        """Where the body turned to ``yaw`` at (x, y) overlaps nothing, moved out of each
        obstacle it is in along the shortest way (twice more for a corner); None if the
        way out ends inside something."""
        for _ in range(SLIDES):
            out = way_out(self.body(x, y, yaw), near)
            if out is None:
                return x, y
            depth_m, (nx, ny) = out
            x, y = x + (depth_m + SKIN_M) * nx, y + (depth_m + SKIN_M) * ny
        return (x, y) if separation(self.body(x, y, yaw), near).min() > 0.0 else None

    def turn_in_place(self, x: float, y: float, yaw0: float, yaw1: float,
                       near: np.ndarray) -> float:
        """The furthest heading from ``yaw0`` toward ``yaw1`` the body can turn to in place."""
        free, blocked = 0.0, 1.0  # fractions of the turn
        for _ in range(TURN_HALVINGS):
            mid = 0.5 * (free + blocked)
            if separation(self.body(x, y, yaw0 + mid * (yaw1 - yaw0)), near).min() > 0.0:
                free = mid
            else:
                blocked = mid
        return yaw0 + free * (yaw1 - yaw0)

    def contact(self, pose: tuple[float, float, float], near: np.ndarray
                ) -> tuple[float, float] | None:
        """Where a contact began this tick (the body's corner nearest the obstacle), if one
        did; keeps whether the body is touching anything."""
        if not len(near):
            self.touching = False
            return None
        body = self.body(*pose)
        gaps = separation(body, near)
        touching = bool(gaps.min() <= CONTACT_MARGIN_M)
        began = touching and not self.touching
        self.touching = touching
        if not began:
            return None
        self.count += 1
        obstacle = near[int(np.argmin(gaps))]
        corner = body[int(np.argmin(points_polygon_distance(body, obstacle)))]
        return float(corner[0]), float(corner[1])


class KinematicSimulator(DrivenRobot):
    """One robot in one world, moved by its base's model and stopped by exact geometry."""

    def __init__(self, world: World, config: SimConfig | None = None, seed: int = 0,
                 start: Pose2D | None = None, gui: bool = False) -> None:
        super().__init__(world, config, seed, start)
        del gui  # nothing to show: there is no scene
        self.geometry = Contacts(world, self.config.robot)
        self._yaw = self.start.yaw  # unwrapped, as a revolute joint's angle
        self._velocity = Twist()

    def tick(self, quiet: bool = False) -> RobotState | None:
        """Advance one tick of physics steps and report the new state (None when
        ``quiet`` and no contact began: see :meth:`services.sim.simulator.Simulator.tick`)."""
        hz = self.config.physics_hz
        dt = 1.0 / hz
        x0, y0, yaw0 = self._pose.x, self._pose.y, self._yaw
        x, y, yaw = x0, y0, yaw0
        sp = self.base.setpoint
        for _ in range(self.config.substeps):
            sp = self.base.step(self.steps / hz, dt)
            mid = yaw + 0.5 * sp.wz * dt
            c, s = math.cos(mid), math.sin(mid)
            x += (c * sp.vx - s * sp.vy) * dt
            y += (s * sp.vx + c * sp.vy) * dt
            yaw += sp.wz * dt
            self.steps += 1
        (x, y, yaw), cut, contact_xy = self.geometry.resolve((x0, y0, yaw0), (x, y, yaw))
        self.contacts, self._touching = self.geometry.count, self.geometry.touching
        if cut:  # what the body really did over the tick, in its own frame
            tick_s = self.config.substeps * dt
            vxw, vyw = (x - x0) / tick_s, (y - y0) / tick_s
            c, s = math.cos(yaw), math.sin(yaw)
            self._velocity = Twist(c * vxw + s * vyw, -s * vxw + c * vyw, (yaw - yaw0) / tick_s)
        else:
            self._velocity = sp
        pose = Pose2D(x, y, wrap_angle(yaw))
        odom_pose = self._dead_reckon(pose) if self.odometry_on else self.odometry.pose
        self._pose, self._yaw = pose, yaw
        if quiet and contact_xy is None:
            return None
        return self._state(pose, self._velocity, odom_pose, contact_xy)

    def observe(self) -> RobotState:
        """The current state without advancing time (no contact event, odometry as is)."""
        return self._state(self._pose, self._velocity, self.odometry.pose, None)


