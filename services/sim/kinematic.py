"""The kinematic engine: the base's own model integrated exactly, contacts by geometry.

No physics solver. Each physics step moves the body exactly as the base's setpoint says
(the limits and ramps of :class:`services.sim.omni_base.OmniBase`, heading at mid-step,
as the PyBullet engine commands its joint motors), and each tick's move is checked
against the world's walls and boxes as the footprint's exact overlap with convex
polygons (:mod:`services.sim.contacts`). A move that would penetrate turns first, as far
as it can, then translates up to the first contact, and what is left of the translation
slides along the surface it met (twice more at most: a corner;
:mod:`services.sim.blocking`). A body pressed into a wall stays at it, a skin's width
away; a contact counts when the body comes within the contact margin of an obstacle, as
PyBullet's contact points do.
"""

from __future__ import annotations

import math

import numpy as np

from services.sim.contacts import Contacts
from services.sim.drive import DrivenRobot, SimConfig
from shared.geometry import Pose2D, wrap_angle
from shared.robot import RobotState, Twist
from shared.world import World

ONE = np.zeros(1, dtype=np.intp)  # the simulator's one room of its Contacts


class KinematicSimulator(DrivenRobot):
    """One robot in one world, moved by its base's model and stopped by exact geometry."""

    def __init__(self, world: World, config: SimConfig | None = None, seed: int = 0,
                 start: Pose2D | None = None, gui: bool = False) -> None:
        super().__init__(world, config, seed, start)
        del gui  # nothing to show: there is no scene
        self.geometry = Contacts(1, self.config.robot)
        self.geometry.place(0, world)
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
        (x, y, yaw), cut, contact_xy = self._resolve((x0, y0, yaw0), (x, y, yaw))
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

    def _resolve(self, start: tuple[float, float, float], end: tuple[float, float, float]):
        """The tick's move through the contacts, with their free-distance test first in
        plain floats (the same test they make, for the common case of nothing near)."""
        g = self.geometry
        step_m = math.hypot(end[0] - start[0], end[1] - start[1])
        if g.travel_m[0] + step_m < g.free_m[0]:
            g.travel_m[0] += step_m
            g.touching[0] = self._touching = False
            return end, False, None
        pose, cut, began = g.resolve(ONE, np.array([start]), np.array([end]))
        self.contacts, self._touching = int(g.count[0]), bool(g.touching[0])
        return tuple(pose[0].tolist()), bool(cut[0]), began[0]

    def observe(self) -> RobotState:
        """The current state without advancing time (no contact event, odometry as is)."""
        return self._state(self._pose, self._velocity, self.odometry.pose, None)


