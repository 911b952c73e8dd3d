"""The localiser as a node: ``odom`` and ``lidar/scan`` in, ``localiser/pose`` and features out.

In a trial it starts from the true start pose perturbed by a seeded error (up to
``INITIAL_ERROR`` in each of x, y and yaw); live, from ``--initial``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from services.localiser.localiser import PRESETS, Estimate, Localiser, LocaliserConfig
from services.perception.walls import map_edges
from shared import keys
from shared import messages as m
from shared.geometry import Pose2D, wrap_angle
from shared.keys import Topic
from shared.roles.estimator import EstimatorKind
from shared.roles.node import FollowsRun, Output, RunWatch
from shared.world import World

INITIAL_ERROR = (0.5, 0.5, math.radians(20.0))  # m, m, rad: the largest initial error drawn


def _xyz(points: np.ndarray) -> np.ndarray:
    """``(n, 2)`` -> ``(n, 3)`` float32 with z = 0, as the wire carries points."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 2)
    return np.column_stack([pts, np.zeros(len(pts), np.float32)])


def pose_message(t: float, est: Estimate, solve_ms: float) -> m.LocaliserPose:
    p = est.pose
    alts = np.array([a.to_xyt() for a in est.alternatives], np.float32).reshape(-1, 3)
    return m.LocaliserPose(t=t, x=p.x, y=p.y, yaw=p.yaw, valid=int(est.valid),
                           ambiguous=int(est.ambiguous), alternatives=alts,
                           matches=est.matches, max_match_error_m=est.max_match_error_m,
                           residual_m=est.residual_m, solve_ms=solve_ms)


def features_message(t: float, est: Estimate) -> m.LocaliserFeatures:
    f = est.features
    ends = np.vstack([s.endpoints for s in f.lines]) if f.lines else np.zeros((0, 2))
    pairs = np.zeros((len(f.pairs), 3), np.float32)
    if len(f.pairs):
        pairs[:, :2] = f.pairs
        pairs[:, 2] = np.linalg.norm(f.corners[f.pairs[:, 0]] - f.model[f.pairs[:, 1]], axis=1)
    return m.LocaliserFeatures(t=t, lines=_xyz(ends), corners=_xyz(f.corners),
                               model=_xyz(f.model), pairs=pairs)


class LocaliserNode(FollowsRun):
    """Predicts with each odometry message, solves on each scan."""

    name = "localiser"
    inputs = (keys.ODOM, keys.SCAN)  # odometry first at equal times
    latest_only = True
    done = False

    def __init__(self, localiser: Localiser,
                 restart: Callable[[], Localiser] | None = None) -> None:
        """``restart`` (live) gives a fresh localiser when the simulator restarts."""
        self.localiser, self.restart = localiser, restart
        self.watch = RunWatch()

    def receive(self, topic: Topic, msg: m.Message) -> list[Output]:
        if isinstance(msg, m.Odometry) and self.restart is not None:  # live
            admitted = self.watch.follow(topic, msg, self._start_afresh)
            if not admitted:
                return []
            msg = admitted[-1][1]  # odometry is a pose: the newest is what counts
        if isinstance(msg, m.Odometry):
            self.localiser.predict(Pose2D(msg.x, msg.y, msg.yaw))
            return []
        assert isinstance(msg, m.LidarScan)
        t0 = time.perf_counter()
        est = self.localiser.step(msg.points)
        solve_ms = (time.perf_counter() - t0) * 1e3
        out: list[Output] = [(keys.LOCALISER_FEATURES, features_message(msg.t, est))]
        if est.pose is not None:
            out.insert(0, (keys.LOCALISER_POSE, pose_message(msg.t, est, solve_ms)))
        return out

    def _start_afresh(self) -> None:
        """Odometry and the robot are back at the start: a fresh localiser."""
        assert self.restart is not None
        self.localiser = self.restart()

    def close(self) -> None:
        """Nothing to release."""


def perturbed(start: Pose2D, rng: np.random.Generator) -> Pose2D:
    """The true start with a uniform error of up to :data:`INITIAL_ERROR` per axis."""
    dx, dy, dyaw = (rng.uniform(-e, e) for e in INITIAL_ERROR)
    return Pose2D(start.x + dx, start.y + dy, wrap_angle(start.yaw + dyaw))


def build(world: World, config: LocaliserConfig, rng: np.random.Generator,
          start: Pose2D | None) -> LocaliserNode:
    initial = perturbed(start, rng) if start is not None else None
    return LocaliserNode(Localiser(world.rooms, config, rng, initial, map_edges(world)))


def build_live(world: World, config: LocaliserConfig, rng: np.random.Generator,
               initial: Pose2D | None) -> LocaliserNode:
    def fresh() -> Localiser:
        return Localiser(world.rooms, config, rng, initial, map_edges(world))
    return LocaliserNode(fresh(), restart=fresh)


LOCALISER = EstimatorKind("localiser", PRESETS, build, default_preset="robust",
                          build_live=build_live)
