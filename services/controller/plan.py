"""``plan``: a localised systematic sweep of the reachable floor.

From its first pose it lays lanes over the reachable floor (:mod:`lanes`), visits them
nearest end first, routes each transfer around walls and boxes (:mod:`transfers`) and
follows the path at one heading, sideways where the path goes sideways, within the
base's speed and acceleration. It knows where it is from the localiser (preset
``default``) or from odometry after the localiser's first fix (``odometry``). A lost
localiser stops it until the estimate is valid again; the live scan stops it before
anything nearer than the plan expects, and a stretch blocked for a while is skipped.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from services.controller.lanes import (
    LaneConfig,
    body,
    centre_space,
    free_space,
    lane_heading,
    lanes,
)
from services.controller.sweep_path import detour, grown, lay
from services.perception.walls import map_edges
from shared import messages as m
from shared.config import check_numbers
from shared.geometry import Pose2D, wrap_angle
from shared.robot import RobotConfig
from shared.roles.controller import ControllerKind
from shared.roles.plugin import Command, Observation, built_in
from shared.schedule import CONTROL_PERIOD_S
from shared.world import World

log = logging.getLogger("zencomp.plan")
Point2 = tuple[float, float]
STOP_SPEED = 0.06  # m/s at the path's last point
DETOUR_RANGE_M = 2.0  # unmapped scan points this near are laid round
LOOK_AHEAD = 6     # waypoints looked at for the speed to meet their corners


@dataclass(frozen=True)
class PlanParams:
    """Speeds, gains and the safety layer's margins."""

    max_speed_mps: float = 1.2
    accel_mps2: float = 1.5            # below the base's 2 m/s^2
    lookahead_m: float = 0.2
    arrive_m: float = 0.02
    heading_gain_per_s: float = 3.0
    max_turn_radps: float = 2.0
    stop_margin_m: float = 0.06        # the body stops this far short of the unexpected
    surprise_m: float = 0.08           # an obstacle this much nearer than planned is one
    unmapped_m: float = 0.08           # a scan point this far from every mapped wall or box
    transfer_clearance_m: float = 0.06  # transfers keep this much more room than lanes
    corner_slack_m: float = 0.02       # how far a corner taken at speed may swing wide
    align_rad: float = 0.05            # first turn in place to the sweep's heading
    detour_after_s: float = 0.5        # stopped this long: the path goes round what stops it
    skip_after_s: float = 3.0          # a stretch still blocked this long is left out
    use_localiser: bool = True         # False: odometry alone after the first fix
    lanes: LaneConfig = field(default_factory=LaneConfig)

    def __post_init__(self) -> None:
        check_numbers(self)


class PlannedSweep:
    """The ``plan`` controller (see the module doc)."""

    needs = ("localiser", "lidar", "odom")

    def __init__(self, params: PlanParams, rng: np.random.Generator, world: World) -> None:
        self.p, self.world, self.robot = params, world, RobotConfig()
        self.edges = map_edges(world)
        self.heading = lane_heading(world)
        self.path: list[tuple[Point2, bool]] = []   # (waypoint, on a lane)
        self.k = 0                                   # the waypoint being driven to
        self.odom_to_world: Pose2D | None = None
        self.v = np.zeros(2)                          # commanded world velocity
        self.blocked_since: float | None = None
        self.detoured = False            # this stop has laid the path again already
        self.lost_lane_m = 0.0           # lane length given up to unmapped obstacles

    # ---- planning ---------------------------------------------------------------------
    def _plan(self, here: Pose2D) -> None:
        self.free = centre_space(self.world, self.robot, self.heading, here, self.p.lanes)
        pieces = free_space(self.world, self.robot, self.heading, here, self.p.lanes)
        todo = lanes(pieces, self.heading, self.robot.width_m - self.p.lanes.overlap_m,
                     self.p.lanes)
        self.path = lay(self.free, todo, (here.x, here.y), self.p.transfer_clearance_m)
        self.k = 1

    def _detour(self, here: Pose2D, seen: np.ndarray) -> None:
        """Lay the path again around what the scan shows and the map does not have."""
        obstacle = grown(seen, body(self.robot, self.heading), self.p.lanes.margin_m)
        self.free, self.path, lost_m = detour(
            self.free, self.path, self.k, (here.x, here.y), obstacle,
            self.p.transfer_clearance_m, self.p.lanes.min_lane_m)
        self.k, self.lost_lane_m = 1, self.lost_lane_m + lost_m
        log.info("plan: %d unmapped points ahead; path laid again around them (%.1f m of "
                 "lane given up)", len(seen), lost_m)

    # ---- where the robot is -----------------------------------------------------------
    def _pose(self, obs: Observation) -> Pose2D | None:
        est, odom = obs.localiser, obs.odom
        fix = est is not None and est.valid
        if odom is not None and fix and (self.p.use_localiser or self.odom_to_world is None):
            self.odom_to_world = Pose2D(est.x, est.y, est.yaw).compose(
                Pose2D(odom.x, odom.y, odom.yaw).inverse())
        if self.p.use_localiser:
            return Pose2D(est.x, est.y, est.yaw) if fix else None
        if self.odom_to_world is None or odom is None:
            return None
        return self.odom_to_world.compose(Pose2D(odom.x, odom.y, odom.yaw))

    # ---- driving ----------------------------------------------------------------------
    def step(self, obs: Observation) -> Command:
        pose = self._pose(obs)
        if pose is None:
            self.v[:] = 0.0
            return Command(state="LOST" if self.path else "WAITING")
        if not self.path:
            turn = wrap_angle(self.heading - pose.yaw)
            if abs(turn) > self.p.align_rad:  # turn in place first: a turning body sweeps wide
                wz = float(np.clip(self.p.heading_gain_per_s * turn, -self.p.max_turn_radps,
                                   self.p.max_turn_radps))
                return Command(0.0, 0.0, wz, state="ALIGN")
            self._plan(pose)
        here = np.array([pose.x, pose.y])
        while self.k < len(self.path) and \
                np.linalg.norm(np.array(self.path[self.k][0]) - here) < self.p.arrive_m:
            self.k += 1
        if self.k >= len(self.path):
            self.v[:] = 0.0
            return Command(state="DONE", markers=self._markers(pose, None))
        target, on_lane = self.path[self.k]
        want = self._velocity(here, np.array(target))
        want = self._safe(obs, pose, want, np.linalg.norm(np.array(target) - here))
        dv = want - self.v
        limit = self.p.accel_mps2 * CONTROL_PERIOD_S
        if np.linalg.norm(dv) > limit:
            dv *= limit / np.linalg.norm(dv)
        self.v = self.v + dv
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        vx, vy = c * self.v[0] + s * self.v[1], -s * self.v[0] + c * self.v[1]
        wz = float(np.clip(self.p.heading_gain_per_s * wrap_angle(self.heading - pose.yaw),
                           -self.p.max_turn_radps, self.p.max_turn_radps))
        state = "BLOCKED" if self.blocked_since is not None else ("LANE" if on_lane
                                                                   else "TRANSFER")
        return Command(vx, vy, wz, state=f"{state} {self.k}/{len(self.path) - 1}",
                       markers=self._markers(pose, target))

    def _velocity(self, here: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Toward a point ``lookahead`` along the path, slowing into sharp corners."""
        prev = np.array(self.path[self.k - 1][0])
        seg = target - prev
        length = float(np.linalg.norm(seg))
        u = seg / length if length > 1e-9 else np.zeros(2)
        along = float(np.clip(np.dot(here - prev, u), 0.0, length))
        carrot = prev + u * min(length, along + self.p.lookahead_m)
        speed = self._speed_limit(float(np.linalg.norm(target - here)))
        gap = carrot - here
        dist = float(np.linalg.norm(gap))
        return gap / dist * min(speed, dist / CONTROL_PERIOD_S) if dist > 1e-9 else gap

    def _corner_speed(self, into: np.ndarray, out: np.ndarray | None) -> float:
        """The speed at which a turn from ``into`` to ``out`` swings at most
        ``corner_slack_m`` wide. Turning a velocity v through an angle a drifts about
        v^2 h / accel off the path (h = sin(a/2)) while the velocity turns, plus v h L
        while the command is on its way (L: two periods); the speed solves
        v^2 h / accel + v h L = slack."""
        if out is None:
            return STOP_SPEED
        norms = float(np.linalg.norm(into) * np.linalg.norm(out))
        if norms < 1e-12:
            return self.p.max_speed_mps
        cos = float(np.clip(np.dot(into, out) / norms, -1.0, 1.0))
        h = math.sqrt(max(0.0, (1.0 - cos) / 2.0))
        if h < 1e-6:
            return self.p.max_speed_mps
        a, b = h / self.p.accel_mps2, h * 2 * CONTROL_PERIOD_S
        v = (-b + math.sqrt(b * b + 4 * a * self.p.corner_slack_m)) / (2 * a)
        return max(STOP_SPEED, min(self.p.max_speed_mps, v))

    def _speed_limit(self, to_target_m: float) -> float:
        """The fastest speed from which every corner of the next few metres of path can
        still be slowed to (see :meth:`_corner_speed`)."""
        limit, ahead = self.p.max_speed_mps, to_target_m
        late = float(np.linalg.norm(self.v)) * CONTROL_PERIOD_S + self.p.arrive_m
        for j in range(self.k, min(self.k + LOOK_AHEAD, len(self.path))):
            here = np.array(self.path[j][0])
            nxt = np.array(self.path[j + 1][0]) - here if j + 1 < len(self.path) else None
            corner = self._corner_speed(here - np.array(self.path[j - 1][0]), nxt)
            limit = min(limit, math.sqrt(corner ** 2
                                         + 2 * self.p.accel_mps2 * max(0.0, ahead - late)))
            if nxt is None or ahead > 2.0:
                break
            ahead += float(np.linalg.norm(nxt))
        return limit

    def _safe(self, obs: Observation, pose: Pose2D, want: np.ndarray,
              planned_m: float) -> np.ndarray:
        """Slower (or stopped) before anything the scan shows nearer than the plan."""
        speed = float(np.linalg.norm(want))
        pts = obs.points[:, :2] if obs.scan is not None else np.zeros((0, 2))
        if len(pts):  # what the map explains was planned around: only the rest can surprise
            seen = self.edges.distance(pose.transform_points(pts))
            pts = pts[seen > self.p.unmapped_m]
        if speed < 1e-6 or not len(pts):
            self.blocked_since, self.detoured = None, False
            return want
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        u = np.array([c * want[0] + s * want[1], -s * want[0] + c * want[1]]) / speed
        n = np.array([-u[1], u[0]])
        corners = body(self.robot, 0.0)
        front, side = float(np.max(corners @ u)), corners @ n
        along, across = pts @ u, pts @ n
        beside = (across > side.min() - 0.005) & (across < side.max() + 0.005)
        ahead = along[(along > 0) & beside] - front
        free = float(ahead.min()) if len(ahead) else math.inf
        if free >= planned_m - self.p.surprise_m:
            self.blocked_since, self.detoured = None, False
            return want
        # the scan is up to a period old and the command takes a period to act
        late_m = 2 * CONTROL_PERIOD_S * float(np.linalg.norm(self.v))
        allowed = math.sqrt(2 * self.p.accel_mps2
                            * max(0.0, free - self.p.stop_margin_m - late_m))
        if allowed < 0.05:
            self.blocked_since = self.blocked_since if self.blocked_since is not None \
                else obs.t
            stopped_s = obs.t - self.blocked_since
            if stopped_s >= self.p.detour_after_s and not self.detoured:
                near = pts[np.hypot(pts[:, 0], pts[:, 1]) < DETOUR_RANGE_M]
                self._detour(pose, pose.transform_points(near))
                self.detoured = True
            elif stopped_s >= self.p.skip_after_s:
                self.k, self.blocked_since = self.k + 1, None  # leave this stretch out
            return np.zeros(2)
        return want * min(1.0, allowed / speed)

    def _markers(self, pose: Pose2D, target: Point2 | None) -> m.ControllerMarkers:
        """The lanes still to sweep (up to 40) and the current target, robot frame."""
        ends = [(self.path[i - 1][0], self.path[i][0])
                for i in range(max(self.k, 1), len(self.path)) if self.path[i][1]][:40]
        to_robot = pose.inverse()
        flat = np.array([q for pair in ends for q in pair], float).reshape(-1, 2)
        local = to_robot.transform_points(flat) if len(flat) else np.zeros((0, 2))
        segs = np.column_stack([local, np.zeros(len(local))]).astype(np.float32)
        if target is None:
            return m.ControllerMarkers(t=0.0, points=np.zeros((0, 3), np.float32), labels="",
                                       segments=segs, image_boxes=np.zeros((0, 3), np.float32))
        aim = to_robot.transform_points(np.array([target], float))[0]
        return m.ControllerMarkers(t=0.0, points=np.array([[aim[0], aim[1], 0.0]], np.float32),
                                   labels="target", segments=segs,
                                   image_boxes=np.zeros((0, 3), np.float32))


PRESETS = {"default": PlanParams(), "odometry": PlanParams(use_localiser=False)}
PLAN = ControllerKind("plan", PRESETS, built_in(PlannedSweep), default_preset="default",
                      summary="localised lanes over the reachable floor")
