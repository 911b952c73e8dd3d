"""The localisation tasks (the original Activity 2): static, moving and closed-loop trials.

The evaluator compares each ``localiser/pose`` with the ground truth at the same
sim time and with odometry alone from the true start: position and yaw error over
time, convergence (< 0.5 m as the paper defines it, and < 5 cm), valid-solve rate,
lost events, and, in closed loop, the true error at each waypoint arrival.
"""

from __future__ import annotations

import math

import numpy as np

from services.localiser.report import LOCALISE_SUMMARY, render_trajectories
from shared import keys
from shared import messages as m
from shared.geometry import Pose2D, wrap_angle
from shared.roles.node import Output
from shared.roles.task import Task
from shared.routes import corner_tour
from shared.world import World

CONVERGED_M = (0.5, 0.05)   # the paper's convergence threshold, and a tight one
LOST_M = 0.5                # error above this after convergence is a lost event
TIMELINE_PERIOD_S = 0.5


def _stats(values: list[float], scale: float = 1.0) -> dict[str, float]:
    if not values:
        return {"mean": None, "p95": None, "max": None}
    v = np.asarray(values) * scale
    return {"mean": round(float(v.mean()), 5), "p95": round(float(np.percentile(v, 95)), 5),
            "max": round(float(v.max()), 5)}


class LocaliseTrial:
    """Scores a localiser against the ground truth."""

    inputs = (keys.ODOM, keys.POSE, keys.LOCALISER_POSE, keys.CONTROLLER_STATE)

    def __init__(self, world: World, duration_s: float, closed: bool = False) -> None:
        self.world, self.duration_s, self.closed = world, duration_s, closed
        self.goals = corner_tour(world) if closed else []
        self.truth: dict[float, Pose2D] = {}
        self.start: Pose2D | None = None
        self.odom: Pose2D | None = None
        self.t0 = self.last_t = None
        self.samples: list[tuple[float, float, float, float, int]] = []  # t, e, yaw, odom e, ok
        self.track: list[tuple[float, ...]] = []  # t, true x y, estimate x y, odom x y
        self.arrivals: list[float] = []
        self.solve_ms: list[float] = []
        self.finished = False

    @property
    def done(self) -> bool:
        elapsed = 0.0 if self.t0 is None else self.last_t - self.t0
        return self.finished or elapsed >= self.duration_s - 1e-9

    def feed(self, topic: keys.Topic, msg: m.Message) -> list[Output]:
        if self.done:
            return []
        if isinstance(msg, m.Odometry):
            self.odom = Pose2D(msg.x, msg.y, msg.yaw)
        elif isinstance(msg, m.Pose):
            pose = Pose2D(msg.x, msg.y, msg.yaw)
            self.start = self.start or pose
            self.t0 = msg.t if self.t0 is None else self.t0
            self.last_t = msg.t
            self.truth = {t: p for t, p in self.truth.items() if t > msg.t - 1.0}
            self.truth[msg.t] = pose
        elif isinstance(msg, m.LocaliserPose):
            self._score(msg)
        elif isinstance(msg, m.ControllerState):
            self._arrival(msg)
        return []

    def _score(self, msg: m.LocaliserPose) -> None:
        truth = self.truth.get(msg.t)
        if truth is None or self.start is None:
            return
        odom = self.start.compose(self.odom) if self.odom is not None else self.start
        e = math.hypot(msg.x - truth.x, msg.y - truth.y)
        yaw = abs(wrap_angle(msg.yaw - truth.yaw))
        self.samples.append((msg.t - self.t0, e, yaw, odom.distance_to(truth), msg.valid))
        self.track.append((truth.x, truth.y, msg.x, msg.y, odom.x, odom.y))
        self.solve_ms.append(msg.solve_ms)

    def _arrival(self, msg: m.ControllerState) -> None:
        if msg.state == "DONE":
            self.finished = True
        if not msg.state.startswith("ARRIVED") or not self.truth:
            return
        goal = self.goals[int(msg.state.split()[1])]
        truth = self.truth[max(self.truth)]
        self.arrivals.append(math.dist(goal, (truth.x, truth.y)))

    def result(self) -> dict:
        s = self.samples
        conv = {}
        for limit in CONVERGED_M:
            hit = next((r[0] for r in s if r[1] < limit), None)
            conv[f"converged_{round(limit * 100)}cm_s"] = None if hit is None else round(hit, 4)
        loose, tight = conv["converged_50cm_s"], conv["converged_5cm_s"]
        after = [r for r in s if tight is not None and r[0] >= tight]
        lost, above = 0, False
        for r in s:
            if loose is None or r[0] < loose:
                continue
            lost += int(r[1] > LOST_M and not above)
            above = r[1] > LOST_M
        every = round(TIMELINE_PERIOD_S / 0.1)
        out = {"estimates": len(s), "valid_rate": round(sum(r[4] for r in s) / max(1, len(s)), 5),
               **conv, "lost_events": lost,
               "pos_err_m": _stats([r[1] for r in s]),
               "yaw_err_deg": _stats([r[2] for r in s], 180 / math.pi),
               "converged_pos_err_m": _stats([r[1] for r in after]),
               "converged_yaw_err_deg": _stats([r[2] for r in after], 180 / math.pi),
               "odom_err_m": _stats([r[3] for r in s]),
               "final_pos_err_m": round(s[-1][1], 5) if s else None,
               "sim_duration_s": round((self.last_t or 0.0) - (self.t0 or 0.0), 6),
               "timeline": [[round(r[0], 3), round(r[1], 5), round(r[2], 5), round(r[3], 5)]
                            for k, r in enumerate(s) if k % every == 0]}
        if self.closed:
            out["arrival_err_m"] = _stats(self.arrivals)
            out["waypoints_reached"] = len(self.arrivals)
            out["waypoints_total"] = len(self.goals)
        out["timing"] = {"solve_ms": {"p50": round(float(np.percentile(self.solve_ms, 50)), 3),
                                      "p99": round(float(np.percentile(self.solve_ms, 99)), 3)}
                         if self.solve_ms else {}}
        return out

    def artefacts(self, title: str) -> dict[str, bytes]:
        return {".png": render_trajectories(self.world, self.track, self.goals, title)}


def _task(mode: str, controller: str, duration_s: float, **kw: object) -> Task:
    closed = mode == "closed"
    return Task(name=f"localise-{mode}", sensors=("lidar",), controller=controller,
                evaluator=lambda world, d: LocaliseTrial(world, d, closed), service="accuracy",
                summary=LOCALISE_SUMMARY, duration_s=duration_s,
                estimators=("localiser",), preset_of="localiser",
                score=("pos_err_m.mean", False), **kw)


STATIC = _task("static", "idle", 20.0, description="the robot stands; estimation only")
MOVING = _task("moving", "sweep", 60.0, controller_preset="final",
               description="the Activity-1 sweep drives while the localiser estimates")
CLOSED = _task("closed", "waypoints", 120.0,
               description="a controller visits waypoints by the localiser's pose alone")
