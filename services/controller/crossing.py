"""``crossing``: the door task on the map, A -> door -> B's centre -> door -> A's centre.

From its first localised pose the robot turns to the nearest of the door's four axis
headings and keeps it: the omnidirectional base then drives each leg sideways or backwards
as the route goes, so it never turns near a wall. A leg is a route through the robot
centre's free space at that heading (:func:`lanes.centre_space`, :class:`transfers.RoutePlanner`)
to a point before the door, a straight line along the door's normal through its middle,
and a route on to the next room's centre. Speeds, corners and arrival are ``plan``'s
(:mod:`path_speed`); scan points the map does not explain stop the robot short of them
(and the leg is routed round them). The door task's states (ORIENT_TO_DOOR, GOTO_DOOR,
CROSS_DOOR, GOTO_ROOM_CENTER) are reported so the crossing evaluator scores it like the
state machine.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely
from shapely.geometry import LineString, Point, Polygon

from services.controller.lanes import LaneConfig, body, centre_space
from services.controller.path_speed import (
    Following,
    accelerated,
    passed,
    robot_frame,
    speed_limit,
    toward_path,
)
from services.controller.scan_safety import braking_speed, clear_ahead_m, unmapped
from services.controller.sweep_path import grown
from services.controller.transfers import RoutePlanner, nearest_free
from services.perception.walls import map_edges
from shared import messages as m
from shared.config import check_numbers
from shared.geometry import Pose2D, wrap_angle
from shared.robot import RobotConfig
from shared.roles.controller import ControllerKind
from shared.roles.plugin import Command, Observation, built_in
from shared.schedule import CONTROL_PERIOD_S
from shared.world import Door, World

Point2 = tuple[float, float]
Stop = tuple[Point2, str, bool]  # (where, the state driving there, straight from the last)


@dataclass(frozen=True)
class CrossingParams:
    """Path following and the stop (:class:`Following`, as ``plan``'s), the route."""

    follow: Following = field(default_factory=Following)
    arrive_m: float = 0.03
    approach_m: float = 0.7          # the straight crossing starts and ends this far out
    route_clearance_m: float = 0.06  # routes keep this much more room than the free space
    lanes: LaneConfig = field(default_factory=LaneConfig)

    def __post_init__(self) -> None:
        check_numbers(self)


def connecting_door(world: World) -> Door | None:
    """The door between the first two rooms: the one nearest both of them."""
    if len(world.rooms) < 2 or not world.doors:
        return None
    rooms = [Polygon(r.footprint()) for r in world.rooms[:2]]
    return min(world.doors, key=lambda d: sum(r.distance(Point(d.center)) for r in rooms))


def door_normal(door: Door, toward: Point2) -> np.ndarray:
    """The door's unit normal pointing to the side of ``toward``."""
    n = np.array([-math.sin(door.yaw_rad), math.cos(door.yaw_rad)])
    return n if float(n @ (np.asarray(toward) - np.asarray(door.center))) >= 0 else -n


def axis_heading(door: Door | None, yaw: float) -> float:
    """Of the headings along and across the door, the one nearest ``yaw``."""
    if door is None:
        return yaw
    base = door.yaw_rad + math.pi / 2
    return min((wrap_angle(base + k * math.pi / 2) for k in range(4)),
               key=lambda h: abs(wrap_angle(h - yaw)))


def roomy(free: Polygon, clearance_m: float) -> Polygon:
    """``free`` less ``clearance_m`` all round, or ``free`` where that would split it."""
    less = free.buffer(-clearance_m, join_style="mitre")
    return less if isinstance(less, Polygon) and less.area > 0.5 * free.area else free


class MapCrossing:
    """The ``crossing`` controller (see the module doc)."""

    needs = ("localiser", "lidar")

    def __init__(self, params: CrossingParams, rng: np.random.Generator, world: World) -> None:
        self.p, self.world, self.robot = params, world, RobotConfig()
        self.edges, self.door = map_edges(world), connecting_door(world)
        self.heading: float | None = None  # fixed by the first pose
        self.leg = 0                        # 0: A -> B, 1: B -> A, 2: done
        self.free: Polygon | None = None
        self.path = np.zeros((0, 2))
        self.labels: list[str] = []         # the state of the stretch ending at each waypoint
        self.stops: list[tuple[Stop, int]] = []  # this leg's stops and their waypoints
        self.k = 0
        self.v = np.zeros(2)                # commanded world velocity
        self.blocked_since: float | None = None
        self.detoured = False

    # ---- the legs ---------------------------------------------------------------------
    def _leg_stops(self) -> list[Stop]:
        """Before the door, through it, the far room's centre (nothing once done)."""
        if self.leg >= 2:
            return []
        there = tuple(self.world.rooms[1 - self.leg].center)
        goal = (there, f"GOTO_ROOM_CENTER {self.leg + 1}", False)
        if self.door is None:
            return [goal]
        n = door_normal(self.door, there)
        mid = np.asarray(self.door.center) - np.mean(body(self.robot, self.heading), axis=0)
        before, after = mid - self.p.approach_m * n, mid + self.p.approach_m * n
        return [(tuple(before), f"GOTO_DOOR {self.leg}", False),
                (tuple(after), f"CROSS_DOOR {self.leg}", True), goal]

    def _space(self, free: Polygon) -> None:
        self.free = free
        self.routable = roomy(free, self.p.route_clearance_m)
        self.router = RoutePlanner(self.routable)

    def _lay(self, here: Point2, stops: list[Stop]) -> None:
        """The path from ``here`` through ``stops``: straight where asked and clear."""
        path, self.labels, self.stops, at = [here], [""], [], here
        for where, label, straight in stops:
            q = nearest_free(self.routable, where)
            if straight and self.free.contains(LineString([at, q])):
                hops = [at, q]
            else:
                hops = self.router.route(at, q)
            path += hops[1:]
            self.labels += [label] * (len(hops) - 1)
            self.stops.append(((where, label, straight), len(path) - 1))
            at = q
        self.path, self.k = np.array(path, float), 1

    def _detour(self, here: Pose2D, seen: np.ndarray) -> None:
        """The leg's remaining stops routed again round what the scan shows."""
        obstacle = grown(seen, body(self.robot, self.heading), self.p.lanes.margin_m)
        smaller = self.free.difference(obstacle)
        parts = [g for g in getattr(smaller, "geoms", [smaller]) if isinstance(g, Polygon)]
        if parts:
            self._space(min(parts, key=lambda g: g.distance(shapely.Point(here.x, here.y))))
            self._lay((here.x, here.y), [s for s, i in self.stops if i >= self.k])

    # ---- driving ----------------------------------------------------------------------
    def step(self, obs: Observation) -> Command:
        est = obs.localiser
        if est is None or not est.valid:
            self.v[:] = 0.0
            return Command(state=f"{'IDLE' if self.heading is None else 'LOST'} {self.leg}")
        pose = Pose2D(est.x, est.y, est.yaw)
        if self.heading is None:
            self.heading = axis_heading(self.door, pose.yaw)
        if not len(self.path):
            turn = wrap_angle(self.heading - pose.yaw)
            if abs(turn) > self.p.follow.align_rad:  # in place: a turning body sweeps wide
                return Command(0.0, 0.0, self.p.follow.turn_radps(turn),
                               state=f"ORIENT_TO_DOOR {self.leg}")
            if self.free is None:
                self._space(centre_space(self.world, self.robot, self.heading, pose,
                                         self.p.lanes))
            self._lay((pose.x, pose.y), self._leg_stops())
        here = np.array([pose.x, pose.y])
        while self.k < len(self.path) and passed(self.path[self.k - 1], self.path[self.k],
                                                 here, self.p.arrive_m):
            self.k += 1
        if self.k >= len(self.path):          # the leg is done: the next one next period
            self.v[:] = 0.0
            state = self.labels[-1] if self.leg < 2 and len(self.labels) > 1 else "DONE 2"
            self.leg, self.path = min(self.leg + 1, 2), np.zeros((0, 2))
            return Command(state=state)
        lim, target = self.p.follow.speed, self.path[self.k]
        speed = speed_limit(list(map(tuple, self.path)), self.k,
                            float(np.linalg.norm(target - here)), float(np.linalg.norm(self.v)),
                            self.p.arrive_m, lim)
        want = toward_path(self.path[self.k - 1], target, here, self.p.follow.lookahead_m, speed,
                           CONTROL_PERIOD_S)
        self.v = accelerated(self.v, self._safe(obs, pose, want), lim.accel_mps2,
                             CONTROL_PERIOD_S)
        vx, vy = robot_frame(self.v, pose.yaw)
        state = self.labels[self.k] + (" blocked" if self.blocked_since is not None else "")
        return Command(vx, vy, self.p.follow.turn_radps(wrap_angle(self.heading - pose.yaw)),
                       state=state, markers=self._markers(pose))

    def _safe(self, obs: Observation, pose: Pose2D, want: np.ndarray) -> np.ndarray:
        """``want`` slowed (or stopped) so the body stops short of scan points the map
        does not explain, allowing for the scan's and the command's latency."""
        speed = float(np.linalg.norm(want))
        pts = obs.points[:, :2] if obs.scan is not None else np.zeros((0, 2))
        pts = unmapped(pts, pose, self.edges, self.p.follow.unmapped_m)
        if speed < 1e-6 or not len(pts):
            self.blocked_since, self.detoured = None, False
            return want
        u = np.array(robot_frame(want, pose.yaw)) / speed
        gap = clear_ahead_m(pts, u, body(self.robot, 0.0), 0.01, 0.05)
        allowed = braking_speed(gap, self.p.follow.stop_margin_m, float(np.linalg.norm(self.v)),
                                self.p.follow.speed.accel_mps2)
        if allowed >= 0.05:
            self.blocked_since = None
            return want * min(1.0, allowed / speed)
        self.blocked_since = obs.t if self.blocked_since is None else self.blocked_since
        if obs.t - self.blocked_since >= self.p.follow.detour_after_s and not self.detoured:
            near = pts[np.hypot(pts[:, 0], pts[:, 1]) < 2.0]
            self._detour(pose, pose.transform_points(near))
            self.detoured = True
        return np.zeros(2)

    def _markers(self, pose: Pose2D) -> m.ControllerMarkers:
        """The target and the rest of the leg, robot frame."""
        local = pose.inverse().transform_points(self.path[self.k - 1:])
        flat = np.column_stack([local, np.zeros(len(local))]).astype(np.float32)
        segments = np.repeat(flat, 2, axis=0)[1:-1]
        return m.ControllerMarkers(t=0.0, points=flat[1:2], labels="target",
                                   segments=segments, image_boxes=np.zeros((0, 3), np.float32))


PRESETS = {"default": CrossingParams()}
CROSSING = ControllerKind("crossing", PRESETS, built_in(MapCrossing), default_preset="default",
                          summary="the door task on the map: routed legs through the door")
