"""Coverage evaluator (the original "Aspirator"), from ground-truth poses only.

Two metrics:

* ``tiles_pct`` - the original's: 0.5 m tiles over each room rectangle (200 in the
  10 x 5 m room); a tile counts once the robot centre has been in it; percent of
  all tiles, obstacles and unreachable borders included. With ``tile_alignment =
  "original"`` a point maps to the tile key ``rint((x - left) / tile)``, as the
  original's grid did, which shifts the tiles half a tile toward -x and -y.
* ``swept_pct`` - the physical one: floor swept by the robot's rotated footprint
  (5 cm cells), percent of the reachable free floor (see :mod:`floor`).

``limit_pct`` is what the trial's time allows at best: the share of the reachable floor
a body of the robot's width sweeps at the base's top speed in that time, so a large
room's ``swept_pct`` can be read against it.

Nothing is swept across a hole in the poses longer than ``gap_s`` (the evaluator, the
sim or the bus stalled): what the robot did then is unknown. The evaluator's node
counts such holes for every task (:mod:`shared.roles.gaps`).

``overlap_pct`` says how much of the swept floor was swept again: the share of it
the footprint entered in two or more separate passes (a pass is a run of samples in
which a cell stays under the swept hull).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from services.coverage.floor import FloorGrid, Reachability, reachability
from shared.config import ConfigError, check_numbers, doc
from shared.geometry import Pose2D
from shared.robot import TOP_SPEED_MPS, RobotConfig
from shared.roles.gaps import GapConfig
from shared.schedule import CONTROL_PERIOD_S, TRIAL_DURATION_S
from shared.tiles import TILE_M, TileGrid
from shared.world import World


@dataclass(frozen=True)
class CoverageConfig:
    """Trial length and grid settings."""

    duration_s: float = doc(TRIAL_DURATION_S, "trial length in sim seconds")
    tile_m: float = doc(TILE_M, "side of the original's coverage tiles")
    tile_alignment: str = doc("original", "original (tiles shifted half a tile, as the "
                                          "original's rint keys) or room")
    swept_cell_m: float = doc(0.05, "cell of the swept-floor raster (at most 0.05 m)")
    headings: int = doc(16, "robot headings tried when finding the reachable floor")
    sample_period_s: float = doc(CONTROL_PERIOD_S, "pose sampling period (the original's 100 ms)")
    timeline_period_s: float = doc(1.0, "period of the coverage-over-time samples")
    max_speed_mps: float = doc(2.25, "fastest plausible motion of the robot centre (the "
                                     "base's 1.5 m/s and a margin); a faster jump between "
                                     "two samples invalidates the trial")
    jump_slack_m: float = doc(0.05, "distance always allowed between two samples")
    gap_s: float = doc(GapConfig().gap_s, "a hole in the poses longer than this (sim "
                                          "time) is never swept across")

    def __post_init__(self) -> None:
        check_numbers(self)
        if self.tile_alignment not in ("original", "room"):
            raise ConfigError("CoverageConfig.tile_alignment must be 'original' or 'room'")
        if self.swept_cell_m > 0.05:
            raise ConfigError("CoverageConfig.swept_cell_m must be at most 0.05 m")


@dataclass
class CoverageEvaluator:
    """Accumulates one trial's coverage from a stream of ground-truth poses."""

    world: World
    start: Pose2D
    config: CoverageConfig = field(default_factory=CoverageConfig)
    robot: RobotConfig = field(default_factory=RobotConfig)

    def __post_init__(self) -> None:
        cfg = self.config
        self.tiles = [TileGrid(room, cfg.tile_m, cfg.tile_alignment == "original")
                      for room in self.world.rooms]
        self.visited = [np.zeros(t.shape, dtype=bool) for t in self.tiles]
        self.grid = FloorGrid.around(self.world, cfg.swept_cell_m)
        self.reach: Reachability = reachability(self.world, self.robot, self.grid, self.start,
                                                cfg.headings)
        self.swept = self.grid.zeros()
        self.passes = np.zeros(self.swept.shape, np.uint16)   # entries under the footprint
        self._under = np.full(self.swept.shape, -2, np.int64)  # last sample a cell was under
        self._samples = 0
        self.trajectory: list[tuple[float, float, float]] = []
        self.timeline: list[tuple[float, float, float]] = []
        self.distance_m = 0.0
        self.contacts = 0
        self.t0: float | None = None
        self.elapsed_s = 0.0
        self._last: Pose2D | None = None
        self._last_body = np.zeros((4, 2))
        self._last_t = -np.inf
        self._prev_t = 0.0
        self._reach_cells = int(self.reach.floor.sum())
        self.reachable_m2 = self.reach.floor_area_m2(self.grid)
        self.invalid_reason: str | None = None  # set by an impossible jump
        self.best_tiles_pct = self._best_tiles_pct()

    def _best_tiles_pct(self) -> float:
        xs, ys = self.grid.centres()
        cx, cy = xs[self.reach.centres > 0], ys[self.reach.centres > 0]
        hit = 0
        for tiles in self.tiles:
            row, col, ok = tiles.index(cx, cy)
            hit += len(set(zip(row[ok].tolist(), col[ok].tolist(), strict=True)))
        return 100.0 * hit / self.total_tiles

    @property
    def total_tiles(self) -> int:
        return sum(v.size for v in self.visited)

    @property
    def done(self) -> bool:
        return self.elapsed_s >= self.config.duration_s - 1e-9

    def due(self, t: float) -> bool:
        """Whether a pose at ``t`` would be sampled (else :meth:`update` ignores it)."""
        return self.t0 is None or not (
            self.done or t - self._last_t < self.config.sample_period_s - 1e-9)

    def update(self, t: float, pose: Pose2D, continuous: bool = True) -> None:
        """Add the robot's pose at sim time ``t``.

        Poses are sampled every ``sample_period_s`` (the original polled at 100 ms),
        whatever rate they arrive at; poses after the trial's end are ignored. The
        floor between two samples counts as swept (the hull of both footprints)
        unless ``continuous`` is False (a teleport).
        """
        if self.t0 is None:
            self.t0 = t
        elif not self.due(t):
            return
        self._last_t = t
        self.elapsed_s = t - self.t0
        for tiles, visited in zip(self.tiles, self.visited, strict=True):
            cell = tiles.tile_of(pose.x, pose.y)
            if cell is not None:
                visited[cell] = True
        if self._last is not None and t - self._prev_t > self.config.gap_s:
            continuous = False  # no hull across a hole: what happened in it is unknown
        if self._last is not None and continuous:
            jump_m, dt = pose.distance_to(self._last), t - self._prev_t
            if jump_m > self.config.max_speed_mps * dt + self.config.jump_slack_m:
                continuous = False  # the jump itself is never swept floor nor distance
                self.invalid_reason = self.invalid_reason or (
                    f"the pose jumped {jump_m:.2f} m in {dt:.2f} s at t={t:.2f} s, faster "
                    "than the robot can move (a restart or a false pose)")
        self._prev_t = t
        body = self.robot.footprint(pose)
        swept = body
        if self._last is not None and continuous:
            self.distance_m += pose.distance_to(self._last)
            both = np.vstack([body, self._last_body]).astype(np.float32)
            swept = cv2.convexHull(both).reshape(-1, 2).astype(float)
        self._sweep(swept)
        self._last, self._last_body = pose, body
        self.trajectory.append((t, pose.x, pose.y))
        if not self.timeline or self.elapsed_s - self.timeline[-1][0] \
                >= self.config.timeline_period_s - 1e-9:
            self.timeline.append((round(self.elapsed_s, 6), self.tiles_pct, self.swept_pct))

    def _sweep(self, hull: np.ndarray) -> None:
        """Mark the hull swept; a cell it enters anew starts one more pass over it."""
        window = self.grid.cover(hull)
        self._samples += 1
        if window is None:
            return
        cells, inside = window
        self.swept[cells] |= inside
        under = self._under[cells]
        self.passes[cells] += inside & (under != self._samples - 1)
        under[inside] = self._samples

    @property
    def overlap_pct(self) -> float:
        """Percent of the swept reachable floor swept in two or more passes."""
        swept = (self.swept & self.reach.floor).astype(bool)
        return 100.0 * int((self.passes[swept] >= 2).sum()) / max(1, int(swept.sum()))

    def add_contacts(self, count: int) -> None:
        self.contacts += count

    @property
    def limit_pct(self) -> float:
        """Percent of the reachable floor a body of this width at the base's top speed
        sweeps in the trial's time (100 at most)."""
        reach_m2 = self.reach.floor_area_m2(self.grid)
        best_m2 = self.robot.width_m * TOP_SPEED_MPS * self.config.duration_s
        return 100.0 * min(1.0, best_m2 / max(reach_m2, 1e-9))

    @property
    def tiles_pct(self) -> float:
        return 100.0 * sum(int(v.sum()) for v in self.visited) / self.total_tiles

    @property
    def swept_pct(self) -> float:
        covered = int((self.swept & self.reach.floor).sum())
        return 100.0 * covered / self._reach_cells

    @property
    def remaining_s(self) -> float:
        return max(0.0, self.config.duration_s - self.elapsed_s)

    def result(self) -> dict:
        """The trial's metrics as plain values (for JSON)."""
        return {
            "tiles_pct": round(self.tiles_pct, 4),
            "swept_pct": round(self.swept_pct, 4),
            "best_tiles_pct": round(self.best_tiles_pct, 4),
            "tiles_total": self.total_tiles,
            "reachable_floor_m2": round(self.reach.floor_area_m2(self.grid), 4),
            "unswept_m2": round(self.reach.floor_area_m2(self.grid)
                                * (1.0 - self.swept_pct / 100.0), 4),
            "overlap_pct": round(self.overlap_pct, 4),
            "limit_pct": round(self.limit_pct, 4),
            "distance_m": round(self.distance_m, 4),
            "contacts": self.contacts,
            "sim_duration_s": round(self.elapsed_s, 6),
            "timeline": [[round(v, 4) for v in row] for row in self.timeline],
        } | ({"valid": False, "invalid_reason": self.invalid_reason}
             if self.invalid_reason else {})

