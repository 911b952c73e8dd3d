"""``plan``: a localised systematic sweep of the reachable floor.

From its first pose it lays lanes and edge runs over the reachable floor (:mod:`lanes`),
orders them into a short tour and joins them by exact routes (:mod:`sweep_path`,
:mod:`transfers`), and follows the path at one heading, sideways where the path goes
sideways, within the base's speed and acceleration (:mod:`path_speed`); with the lanes
done, it runs once more along every edge, closer. It knows where it is from the
localiser (preset ``default``) or from odometry after the localiser's first fix
(``odometry``). A lost localiser stops it until the estimate is valid again; the live scan
stops it before anything the map does not explain (:mod:`scan_safety`) and the path is
laid again round it; a progress watchdog leaves out a waypoint it cannot get nearer to.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field, replace
from itertools import pairwise

import numpy as np
import shapely
from shapely.geometry import LineString

from services.controller.lanes import (
    LaneConfig,
    body,
    centre_space,
    centre_spaces,
    lane_heading,
    narrow_parts,
    plan_lanes,
    reached_of,
    unreachable_m2,
)
from services.controller.path_speed import (
    Following,
    SpeedLimits,
    accelerated,
    passed,
    robot_frame,
    speed_limit,
    toward_path,
)
from services.controller.scan_safety import braking_speed, clear_ahead_m, unmapped
from services.controller.sweep_path import detour, grown, lay, path_markers
from services.controller.transfers import RoutePlanner, nearest_free
from services.perception.walls import map_edges
from shared.config import check_numbers
from shared.geometry import Pose2D, wrap_angle
from shared.robot import RobotConfig
from shared.roles.controller import ControllerKind
from shared.roles.plugin import Command, Observation, built_in
from shared.schedule import CONTROL_PERIOD_S
from shared.world import World

log = logging.getLogger("zencomp.plan")
Point2 = tuple[float, float]
DETOUR_RANGE_M = 2.0  # unmapped scan points this near are laid round


@dataclass(frozen=True)
class PlanParams:
    """Path following and the safety layer (:class:`Following`), the plan's own margins
    and the progress watchdog."""

    follow: Following = field(default_factory=Following)
    arrive_m: float = 0.02
    surprise_m: float = 0.08           # an obstacle this much nearer than planned is one
    transfer_clearance_m: float = 0.06  # transfers keep this much more room where it is cheap
    narrow_m: float = 0.2              # free space this narrow for the centre is a passage
    narrow_mps: float = 0.4            # ... and is driven no faster than this
    progress_m: float = 0.02           # nearer the waypoint by this much is progress
    stall_s: float = 3.0               # this long without progress: skip and route again
    use_localiser: bool = True         # False: odometry alone after the first fix
    finish_margin_m: float = 0.015     # the closing pass along every edge keeps this much
    finish: SpeedLimits = field(default_factory=lambda: SpeedLimits(
        max_speed_mps=0.5, corner_slack_m=0.005))
    lanes: LaneConfig = field(default_factory=LaneConfig)

    def __post_init__(self) -> None:
        check_numbers(self)


class PlannedSweep:
    """The ``plan`` controller (see the module doc)."""

    needs = ("localiser", "lidar", "odom")

    def __init__(self, params: PlanParams, rng: np.random.Generator, world: World) -> None:
        self.params, self.world, self.robot = params, world, RobotConfig()
        self.edges = map_edges(world)
        self.heading = lane_heading(world)
        self.path: list[tuple[Point2, bool]] = []   # (waypoint, on a lane)
        self.waypoint = 0                            # index of the one being driven to
        self.odom_to_world: Pose2D | None = None
        self.velocity = np.zeros(2)                  # commanded world velocity
        self.blocked_since: float | None = None
        self.detoured = False            # this stop has laid the path again already
        self.lost_lane_m = 0.0           # lane length given up to unmapped obstacles
        self.stalls, self.skipped_m2, self.unreachable_m2 = 0, 0.0, 0.0
        self.best_m, self.progress_t, self.no_progress_max_s = math.inf, None, 0.0
        self.limits, self.finishing = params.follow.speed, False

    # ---- planning ---------------------------------------------------------------------
    def _plan(self, here: Pose2D) -> None:
        cfg = self.params.lanes
        parts = centre_spaces(self.world, self.robot, self.heading, cfg)  # once per plan
        self._free_is(reached_of(parts, here))
        self.unreachable_m2 = unreachable_m2(self.world, self.robot, self.heading, parts,
                                             self.free)
        todo = plan_lanes(self.world, self.robot, self.heading, self.free, cfg)
        self.path, unrouted = lay(self.free, todo, (here.x, here.y),
                                  self.params.transfer_clearance_m, self.narrow)
        self._laid(unrouted)

    def _finish(self, here: Pose2D) -> None:
        """The lanes are done: run along every edge of the free space once more, slowly
        and closer (``finish_margin_m``), for the strip the lanes' margin left."""
        cfg = replace(self.params.lanes, margin_m=self.params.finish_margin_m)
        self._free_is(centre_space(self.world, self.robot, self.heading, here, cfg))
        runs = [LineString([a, b]) for ring in [self.free.exterior, *self.free.interiors]
                for a, b in pairwise(ring.coords) if math.dist(a, b) >= cfg.min_lane_m]
        self.path, unrouted = lay(self.free, runs, (here.x, here.y), 0.0, self.narrow)
        self.limits, self.finishing = self.params.finish, True
        self._laid(unrouted)

    def _free_is(self, free: shapely.Polygon) -> None:
        """Plan in ``free`` from now on: its narrow passages and its routes."""
        self.free = free
        self.narrow = narrow_parts(free, self.params.narrow_m)
        self.routes = RoutePlanner(free, 0.0, self.narrow)
        shapely.prepare(self.narrow)

    def _laid(self, lost_m: float) -> None:
        """Start on a newly laid path."""
        self.waypoint, self.lost_lane_m = 1, self.lost_lane_m + lost_m

    def _detour(self, here: Pose2D, seen: np.ndarray) -> None:
        """Lay the path again around what the scan shows and the map does not have."""
        obstacle = grown(seen, body(self.robot, self.heading), self.params.lanes.margin_m)
        free, self.path, lost_m = detour(
            self.free, self.path, self.waypoint, (here.x, here.y), obstacle,
            self.params.transfer_clearance_m, self.params.lanes.min_lane_m,
            self.params.narrow_m)
        self._free_is(free)
        self._laid(lost_m)
        log.info("plan: %d unmapped points ahead; path laid again around them (%.1f m of "
                 "lane given up)", len(seen), lost_m)

    def _stalled(self, here: np.ndarray, t: float) -> None:
        """No progress for ``stall_s``: leave the waypoint out and route to the next."""
        self.stalls += 1
        if self.path[self.waypoint][1]:
            left = math.dist(tuple(here), self.path[self.waypoint][0])
            self.skipped_m2 += left * (self.robot.width_m - self.params.lanes.overlap_m)
        self.waypoint += 1
        if self.waypoint < len(self.path):
            start = nearest_free(self.free, (float(here[0]), float(here[1])))
            hop = self.routes.route(start, self.path[self.waypoint][0]) or [start]
            self.path[self.waypoint:self.waypoint] = [(q, False) for q in hop[:-1]]
        self.best_m, self.progress_t, self.blocked_since = math.inf, t, None
        log.info("plan: no progress for %.1f s at (%.2f, %.2f); waypoint left out, routed to "
                 "the next (%d stalls)", self.params.stall_s, here[0], here[1], self.stalls)

    def _watch(self, here: np.ndarray, t: float) -> None:
        """The progress watchdog: nearer the waypoint, or on to the next, is progress."""
        gap = float(np.linalg.norm(np.asarray(self.path[self.waypoint][0]) - here))
        if self.progress_t is None or gap < self.best_m - self.params.progress_m:
            self.best_m, self.progress_t = gap, t
        idle_s = t - self.progress_t
        self.no_progress_max_s = max(self.no_progress_max_s, idle_s)
        if idle_s >= self.params.stall_s:
            self._stalled(here, t)

    def report(self) -> dict:
        """What the trial's result says of the plan beyond the evaluator's figures."""
        return {"stalls": self.stalls, "skipped_m2": round(self.skipped_m2, 4),
                "unreachable_m2": round(self.unreachable_m2, 4),
                "lane_given_up_m": round(self.lost_lane_m, 4),
                "no_progress_max_s": round(self.no_progress_max_s, 3)}

    # ---- where the robot is -----------------------------------------------------------
    def _pose(self, obs: Observation) -> Pose2D | None:
        est, odom = obs.localiser, obs.odom
        fix = est is not None and est.valid
        if odom is not None and fix and (self.params.use_localiser or self.odom_to_world is None):
            self.odom_to_world = Pose2D(est.x, est.y, est.yaw).compose(
                Pose2D(odom.x, odom.y, odom.yaw).inverse())
        if self.params.use_localiser:
            return Pose2D(est.x, est.y, est.yaw) if fix else None
        if self.odom_to_world is None or odom is None:
            return None
        return self.odom_to_world.compose(Pose2D(odom.x, odom.y, odom.yaw))

    # ---- driving ----------------------------------------------------------------------
    def step(self, obs: Observation) -> Command:
        pose = self._pose(obs)
        if pose is None:
            self.velocity[:] = 0.0
            self.progress_t = None  # a lost estimate is not the path's fault
            if not self.path:
                return Command(state="WAITING (no localiser fix yet)")
            return Command(state="LOST (the localiser's estimate is not valid)")
        if not self.path:
            turn = wrap_angle(self.heading - pose.yaw)
            if abs(turn) > self.params.follow.align_rad:  # in place: a turning body sweeps wide
                return Command(0.0, 0.0, self.params.follow.turn_radps(turn), state="ALIGN")
            self._plan(pose)
        here = np.array([pose.x, pose.y])
        while self.waypoint < len(self.path) and passed(
                np.array(self.path[self.waypoint - 1][0]),
                np.array(self.path[self.waypoint][0]), here, self.params.arrive_m):
            self.waypoint, self.best_m, self.progress_t = self.waypoint + 1, math.inf, obs.t
        if self.waypoint < len(self.path):
            self._watch(here, obs.t)
        if self.waypoint >= len(self.path) and self.params.use_localiser and not self.finishing:
            self._finish(pose)
        if self.waypoint >= len(self.path):
            self.velocity[:] = 0.0
            return Command(state="DONE", markers=path_markers(self.path, self.waypoint, pose, None))
        target, on_lane = self.path[self.waypoint]
        want = self._velocity(here, np.array(target))
        want = self._safe(obs, pose, want, np.linalg.norm(np.array(target) - here))
        self.velocity = accelerated(self.velocity, want, self.limits.accel_mps2,
                                    CONTROL_PERIOD_S)
        vx, vy = robot_frame(self.velocity, pose.yaw)
        wz = self.params.follow.turn_radps(wrap_angle(self.heading - pose.yaw))
        step = f"{self.waypoint}/{len(self.path) - 1}"
        if self.blocked_since is not None:
            stopped_s = obs.t - self.blocked_since
            state = f"BLOCKED {step} (an unmapped obstacle ahead for {stopped_s:.1f} s)"
        else:
            phase = ("EDGE" if self.finishing else "LANE") if on_lane else "TRANSFER"
            state = f"{phase} {step}"
        return Command(vx, vy, wz, state=state,
                       markers=path_markers(self.path, self.waypoint, pose, target))

    def _velocity(self, here: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Toward a point ``lookahead`` along the path, slowing into sharp corners and
        through narrow passages."""
        points = [q for q, _ in self.path]
        speed = speed_limit(points, self.waypoint, float(np.linalg.norm(target - here)),
                            float(np.linalg.norm(self.velocity)), self.params.arrive_m, self.limits)
        if shapely.intersects_xy(self.narrow, *here) or shapely.intersects_xy(
                self.narrow, *target):
            speed = min(speed, self.params.narrow_mps)
        return toward_path(np.array(self.path[self.waypoint - 1][0]), target, here,
                           self.params.follow.lookahead_m, speed, CONTROL_PERIOD_S)

    def _safe(self, obs: Observation, pose: Pose2D, want: np.ndarray,
              planned_m: float) -> np.ndarray:
        """Slower (or stopped) before anything the scan shows nearer than the plan."""
        speed = float(np.linalg.norm(want))
        pts = obs.points[:, :2] if obs.scan is not None else np.zeros((0, 2))
        # what the map explains was planned around: only the rest can surprise
        pts = unmapped(pts, pose, self.edges, self.params.follow.unmapped_m)
        if speed < 1e-6 or not len(pts):
            self.blocked_since, self.detoured = None, False
            return want
        u = np.array(robot_frame(want, pose.yaw)) / speed
        corners = body(self.robot, 0.0)
        free = clear_ahead_m(pts, u, corners, 0.005, float(np.max(corners @ u)))
        if free >= planned_m - self.params.surprise_m:
            self.blocked_since, self.detoured = None, False
            return want
        allowed = braking_speed(free, self.params.follow.stop_margin_m,
                                float(np.linalg.norm(self.velocity)), self.limits.accel_mps2)
        if allowed < 0.05:
            self.blocked_since = self.blocked_since if self.blocked_since is not None \
                else obs.t
            if obs.t - self.blocked_since >= self.params.follow.detour_after_s \
                    and not self.detoured:
                near = pts[np.hypot(pts[:, 0], pts[:, 1]) < DETOUR_RANGE_M]
                self._detour(pose, pose.transform_points(near))
                self.detoured = True
            return np.zeros(2)
        return want * min(1.0, allowed / speed)


PRESETS = {"default": PlanParams(), "odometry": PlanParams(use_localiser=False)}
PLAN = ControllerKind("plan", PRESETS, built_in(PlannedSweep), default_preset="default",
                      summary="localised lanes over the reachable floor")
