"""Pose-driven controllers for the localisation task: stand still, or visit waypoints.

``waypoints`` drives the omnidirectional base toward each waypoint in turn using
only the localiser's estimate (never the ground truth): from the room centre to a
point 1 m in from each corner and back, as straight legs that keep away from the
walls. At each waypoint it stops, waits ``dwell_s``, then reports ``ARRIVED <k>``
in ``controller/state`` so an evaluator can measure the true arrival error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.config import check_numbers
from shared.geometry import Pose2D
from shared.robot import Twist
from shared.roles.controller import ControllerKind
from shared.roles.plugin import Command, Observation, built_in
from shared.routes import CORNER_INSET_M, corner_tour
from shared.world import World


@dataclass(frozen=True)
class WaypointParams:
    """Motion and arrival settings."""

    corner_inset_m: float = CORNER_INSET_M
    max_speed_mps: float = 0.6
    gain_per_s: float = 1.5          # speed = gain * distance, capped
    arrive_tol_m: float = 0.02       # estimated distance that counts as there
    dwell_s: float = 1.0
    leg_timeout_s: float = 30.0

    def __post_init__(self) -> None:
        check_numbers(self)


class Idle:
    """Stands still (estimation-only trials)."""

    needs = ("odom",)

    def __init__(self, params: object, rng: np.random.Generator, world: World) -> None:
        pass

    def step(self, obs: Observation) -> Command:
        return Command()


class WaypointFollower:
    """Visits the :func:`~shared.routes.corner_tour` by the localiser's pose."""

    needs = ("localiser",)

    def __init__(self, params: WaypointParams, rng: np.random.Generator, world: World) -> None:
        self.p, self.points = params, corner_tour(world, params.corner_inset_m)
        self.k, self.leg_t0, self.dwell_t0 = 0, None, None

    def _state(self, t: float, name: str, cmd: Twist) -> Command:
        return Command(cmd.vx, cmd.vy, cmd.wz, state=name)

    def step(self, obs: Observation) -> Command:
        t = obs.t
        if self.k >= len(self.points):
            return self._state(t, "DONE", Twist())
        est = obs.localiser
        self.leg_t0 = t if self.leg_t0 is None else self.leg_t0
        target = Pose2D(est.x, est.y, est.yaw).inverse().transform_points(
            np.array([self.points[self.k]]))[0]
        dist = math.hypot(*target)
        if self.dwell_t0 is None and (dist < self.p.arrive_tol_m
                                      or t - self.leg_t0 > self.p.leg_timeout_s):
            self.dwell_t0 = t
        if self.dwell_t0 is not None:
            if t - self.dwell_t0 < self.p.dwell_s - 1e-9:
                return self._state(t, f"DWELL {self.k}", Twist())
            self.k, self.leg_t0, self.dwell_t0 = self.k + 1, None, None
            return self._state(t, f"ARRIVED {self.k - 1}", Twist())
        speed = min(self.p.max_speed_mps, self.p.gain_per_s * dist)
        cmd = Twist(speed * target[0] / dist, speed * target[1] / dist, 0.0)
        return self._state(t, f"GOTO {self.k}", cmd)


IDLE = ControllerKind("idle", {"default": None}, built_in(Idle), default_preset="default",
                      summary="stands still")
WAYPOINTS = ControllerKind("waypoints", {"default": WaypointParams()},
                           built_in(WaypointFollower),
                           default_preset="default",
                           summary="visits waypoints by the localiser's pose")
