"""The LiDAR localiser: the robot's pose in a known room from the walls and corners it sees.

Once its pose is confirmed, the ``robust`` preset (``track_walls``) fits each scan's
points to the map's wall and box edges directly (:func:`~services.perception.walls.track`).
Otherwise, or when that fit fails, per scan: preprocess (the original filters), extract
lines, find corners, bring the map's room corners into the robot frame by the current
estimate, match, optionally keep the consensus set, solve a correction and apply it with
a gain (the original's corner method, the ``seed`` preset). Between scans
odometry can carry the estimate (``use_odometry``). With no estimate at all it
searches a grid of poses first; a rectangle looks the same turned half a turn, so
that search reports every equally good pose and the result stays ``ambiguous``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from services.localiser.corners import CornerConfig, measured_corners, room_corners, to_robot_frame
from services.localiser.solve import associate, consensus, residuals, solve_linear, solve_rigid
from services.perception.lines import LineConfig, Segment, extract_lines
from services.perception.walls import WallTrackConfig, track
from shared.config import ConfigError, check_numbers
from shared.geometry import Pose2D, wrap_angle
from shared.lidar_filters import preprocess
from shared.world import Room

SOLVERS = ("linear", "rigid")


@dataclass(frozen=True)
class LocaliserConfig:
    """Every constant of the localiser, SI units."""

    lines: LineConfig = field(default_factory=LineConfig)
    corners: CornerConfig = field(default_factory=CornerConfig)
    gate_m: float = 1.0                 # Hungarian pairs farther apart are dropped
    use_consensus: bool = False
    consensus_tol_m: float = 0.15
    solver: str = "linear"
    normal_equations: bool = True       # linear solver: (W^T W)^-1 W^T b, as the original
    gain: float = 1.0
    iterations: int = 1                 # match-and-solve rounds per scan
    min_matches: int = 2
    max_match_error_m: float = math.inf  # a solve whose worst pair is farther is refused
    use_odometry: bool = False
    align_heading: bool = False          # turn the estimate so the walls lie along the room
    range_max_m: float = 12.0
    bin_rad: float = 0.01
    isolation_radius_m: float = 0.2
    bootstrap_gate_m: float = 1.5
    bootstrap_steps: int = 5             # grid positions per axis over 80 % of the room
    bootstrap_headings: int = 8
    ambiguity_tol_m: float = 0.05        # hypotheses this close in score are equally good
    recover_after: int = 0               # invalid scans in a row before a global search (0: never)
    track_walls: bool = False            # track on the map's edges; corners only when that fails
    walls: WallTrackConfig = field(default_factory=WallTrackConfig)
    # before the first valid estimate, too few corners in sight: try the walls from the
    # initial pose with wider gates (a large room seen from near one wall shows one corner)
    bootstrap_walls: WallTrackConfig = field(default_factory=lambda: WallTrackConfig(
        rounds=6, gate_first_m=1.0, min_points=120))

    def __post_init__(self) -> None:
        check_numbers(self, unchecked=("max_match_error_m",), nonnegative=("recover_after",))
        if self.solver not in SOLVERS:
            raise ConfigError(f"LocaliserConfig.solver must be one of {SOLVERS}")
        if self.min_matches < 2:
            raise ConfigError("LocaliserConfig.min_matches must be >= 2 (3 unknowns)")


SEED = LocaliserConfig()
ROBUST = replace(SEED, lines=LineConfig(min_points=20, refits=2),
                 corners=CornerConfig(nms_radius_m=0.3), gate_m=2.0, use_consensus=True,
                 solver="rigid", normal_equations=False, iterations=2, use_odometry=True,
                 align_heading=True, recover_after=5, track_walls=True)
PRESETS = {"seed": SEED, "robust": ROBUST}


@dataclass(frozen=True)
class Features:
    """What one scan showed, robot frame: lines, corners, model corners, matched pairs."""

    lines: tuple[Segment, ...] = ()
    corners: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    model: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    pairs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), int))


@dataclass(frozen=True)
class Estimate:
    """The localiser's answer for one scan."""

    pose: Pose2D | None
    valid: bool
    ambiguous: bool = False
    alternatives: tuple[Pose2D, ...] = ()
    matches: int = 0
    max_match_error_m: float = 0.0
    residual_m: float = 0.0
    features: Features = field(default_factory=Features)


def _scaled(delta: Pose2D, gain: float) -> Pose2D:
    return Pose2D(gain * delta.x, gain * delta.y, wrap_angle(gain * delta.yaw))


def symmetric_poses(pose: Pose2D, rooms: tuple[Room, ...]) -> tuple[Pose2D, ...]:
    """The other poses from which the room containing ``pose`` looks the same."""
    room = min(rooms, key=lambda r: math.dist(r.center, (pose.x, pose.y)))
    square = abs(room.size_m[0] - room.size_m[1]) < 1e-6
    turns = (math.pi / 2, math.pi, -math.pi / 2) if square else (math.pi,)
    c = Pose2D(*room.center, 0.0)
    return tuple(c.compose(Pose2D(0, 0, a)).compose(c.inverse()).compose(pose) for a in turns)


def aligned_heading(pose: Pose2D, lines: tuple[Segment, ...], rooms: tuple[Room, ...]
                    ) -> Pose2D:
    """``pose`` turned so the measured lines best run along the room's axes.

    A wall's direction is known up to quarter turns, so the heading error is fixed
    modulo 90 degrees: a support-weighted circular mean of four times each line's
    misalignment. Right whenever the estimate's heading is within 45 degrees.
    """
    room = min(rooms, key=lambda r: math.dist(r.center, (pose.x, pose.y)))
    angles = np.array([math.atan2(s.direction[1], s.direction[0]) for s in lines])
    weights = np.array([s.inliers for s in lines], dtype=float)
    off = 4.0 * (pose.yaw + angles - room.yaw_rad)
    error = math.atan2(float(weights @ np.sin(off)), float(weights @ np.cos(off))) / 4.0
    return Pose2D(pose.x, pose.y, wrap_angle(pose.yaw - error))


class Localiser:
    """Tracks one robot's pose; ``initial`` None means unknown (search first)."""

    def __init__(self, rooms: tuple[Room, ...], config: LocaliserConfig,
                 rng: np.random.Generator, initial: Pose2D | None = None,
                 edges: np.ndarray | None = None) -> None:
        """``edges``: the map's wall and box edges (:func:`walls.map_edges`), for
        ``track_walls``; without them the localiser tracks on corners alone."""
        self.rooms, self.config, self.rng = rooms, config, rng
        self.edges = edges
        self.model_world = room_corners(rooms)
        self.pose = initial
        self.ambiguous = False
        # a known initial pose is the robot's where odometry began (the odom frame's origin),
        # so a localiser that joins late still carries it by all the motion since
        self._odom: Pose2D | None = Pose2D(0.0, 0.0, 0.0) if initial is not None else None
        self.invalid_run = 0  # scans in a row without a valid solve
        self.confirmed = False  # the last scan gave a valid estimate: the prior is good
        self.recoveries = 0   # global searches that found the robot again
        self.started = False  # a valid estimate has been given

    def predict(self, odom: Pose2D) -> None:
        """Carry the estimate by the odometry motion since the last call."""
        if self._odom is not None and self.pose is not None and self.config.use_odometry:
            self.pose = self.pose.compose(self._odom.inverse().compose(odom))
        self._odom = odom

    def _match(self, corners: np.ndarray, pose: Pose2D, gate_m: float
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        model = to_robot_frame(self.model_world, pose)
        rows, cols = associate(corners, model, gate_m)
        if self.config.use_consensus and len(rows):
            keep = consensus(corners[rows], model[cols], self.config.consensus_tol_m)
            rows, cols = rows[keep], cols[keep]
        return model, rows, cols

    def _solve(self, m: np.ndarray, n: np.ndarray) -> Pose2D | None:
        if self.config.solver == "rigid":
            return solve_rigid(m, n)
        return solve_linear(m, n, self.config.normal_equations)

    def step(self, points: np.ndarray) -> Estimate:
        """One scan of ``(N, 3)`` robot-frame points."""
        cfg = self.config
        pts = preprocess(np.asarray(points, dtype=float), cfg.range_max_m, cfg.bin_rad,
                         cfg.isolation_radius_m, "planar")
        if cfg.track_walls and self.edges is not None and self.confirmed:
            tracked = track(pts, self.pose, self.edges, cfg.walls)
            if tracked.ok:
                self.pose, self.invalid_run = tracked.pose, 0
                return Estimate(self.pose, True, self.ambiguous,
                                symmetric_poses(self.pose, self.rooms) if self.ambiguous
                                else (), matches=tracked.matches,
                                max_match_error_m=tracked.max_error_m, residual_m=tracked.rms_m,
                                features=Features(model=to_robot_frame(self.model_world,
                                                                       self.pose)))
        lines = tuple(extract_lines(pts, cfg.lines, self.rng))
        corners = measured_corners(list(lines), cfg.corners)
        if self.pose is None:
            found = self.search(corners)
            if not found:
                return Estimate(None, False, features=Features(lines, corners))
            self.pose, self.ambiguous = found[0], len(found) > 1
        if cfg.align_heading and lines:
            self.pose = aligned_heading(self.pose, lines, self.rooms)
        valid, model = False, np.zeros((0, 2))
        rows = cols = np.zeros(0, int)
        for _ in range(cfg.iterations):
            model, rows, cols = self._match(corners, self.pose, cfg.gate_m)
            if len(rows) < cfg.min_matches:
                break
            worst = float(np.max(np.linalg.norm(corners[rows] - model[cols], axis=1)))
            delta = self._solve(corners[rows], model[cols])
            if delta is None or worst >= cfg.max_match_error_m:
                break
            self.pose, valid = self.pose.compose(_scaled(delta, cfg.gain)), True
        if not valid and not self.started and cfg.track_walls and self.edges is not None:
            first = track(pts, self.pose, self.edges, cfg.bootstrap_walls)
            if first.ok:
                self.pose, valid = first.pose, True
        self.invalid_run = 0 if valid else self.invalid_run + 1
        if cfg.recover_after and self.invalid_run >= cfg.recover_after:
            valid = self._recover(corners)
        self.started = self.started or valid
        model, rows, cols = self._match(corners, self.pose, cfg.gate_m)
        err = np.linalg.norm(corners[rows] - model[cols], axis=1)
        self.confirmed = valid
        return Estimate(
            self.pose, valid, self.ambiguous,
            symmetric_poses(self.pose, self.rooms) if self.ambiguous else (),
            matches=len(rows), max_match_error_m=float(err.max()) if len(err) else 0.0,
            residual_m=float(err.mean()) if len(err) else 0.0,
            features=Features(lines, corners, model, np.column_stack([rows, cols])))

    def _recover(self, corners: np.ndarray) -> bool:
        """Lost for ``recover_after`` scans: search the whole map from this scan and take
        the hypothesis nearest the prediction (ambiguous if others score as well)."""
        found = self.search(corners)
        if not found:
            return False
        prior = self.pose
        self.pose = min(found, key=lambda p: p.distance_to(prior)
                        + abs(wrap_angle(p.yaw - prior.yaw)))
        self.ambiguous, self.invalid_run = len(found) > 1, 0
        self.recoveries += 1
        return True

    def search(self, corners: np.ndarray) -> list[Pose2D]:
        """Grid search for the pose (the original's Activity-4 bootstrap), best first.

        Every candidate with two or more matches is refined by rigid solves; all poses
        whose score (matches, then mean error) ties with the best are returned.
        """
        cfg, scored = self.config, []
        for room in self.rooms:
            c = Pose2D(*room.center, room.yaw_rad)
            span = np.linspace(-0.4, 0.4, cfg.bootstrap_steps)
            for fx in span:
                for fy in span:
                    for k in range(cfg.bootstrap_headings):
                        yaw = 2 * math.pi * k / cfg.bootstrap_headings
                        guess = c.compose(Pose2D(fx * room.size_m[0], fy * room.size_m[1],
                                                 yaw))
                        scored += self._refine(corners, guess)
        if not scored:
            return []
        scored.sort(key=lambda s: (-s[0], s[1]))
        best = scored[0]
        found: list[Pose2D] = []
        for matches, err, pose in scored:
            if matches < best[0] or err > best[1] + cfg.ambiguity_tol_m:
                break
            if all(p.distance_to(pose) > 0.3 or abs(wrap_angle(p.yaw - pose.yaw)) > 0.3
                   for p in found):
                found.append(pose)
        return found

    def _refine(self, corners: np.ndarray, pose: Pose2D) -> list[tuple[int, float, Pose2D]]:
        for _ in range(4):
            model = to_robot_frame(self.model_world, pose)
            rows, cols = associate(corners, model, self.config.bootstrap_gate_m)
            if len(rows) < self.config.min_matches:
                return []
            pose = pose.compose(solve_rigid(corners[rows], model[cols]))
        model = to_robot_frame(self.model_world, pose)
        rows, cols = associate(corners, model, self.config.ambiguity_tol_m * 4)
        if len(rows) < self.config.min_matches:
            return []
        err = residuals(Pose2D(), corners[rows], model[cols])
        return [(len(rows), float(err.mean()), pose)]
