"""The original reactive sweeping controller ("Chocachocha"): SPIRAL, TURN, FORWARD, FOLLOW_WALL.

A faithful port working on LiDAR points only. The original used x right / y forward,
bearing ``phi = atan2(x, y)`` (positive to the right) and positive rotation clockwise;
here everything is REP-103: bearing ``atan2(y, x)`` positive to the left, ``wz``
positive counter-clockwise. So the original's "phi < 0, obstacle on the left" is
``bearing > 0`` here, and its rotation ``rot`` becomes ``wz = -rot``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from shared.config import ConfigError, check_numbers
from shared.lidar_filters import (
    METRICS,
    adjacent_close,
    azimuth,
    bin_winners,
    has_neighbour,
    planar_ranges,
)
from shared.roles.controller import ControllerKind
from shared.roles.plugin import Command, Observation, built_in
from shared.wire import YAW_RATE_MAX_RADPS

STATES = ("SPIRAL", "TURN", "FORWARD", "FOLLOW_WALL")


@dataclass(frozen=True)
class FollowBand:
    """One FOLLOW_WALL case: a range interval of the closest point and the response."""

    low_m: float
    high_m: float
    adv_mps: float
    rot_radps: float


@dataclass(frozen=True)
class SweepParams:
    """Every constant of the controller, SI units; rotations are magnitudes."""

    turn_trigger_m: float = 0.6            # D_T
    min_threshold_m: float = 0.05          # T_min
    brake_max: float = 100.0               # B_max (dimensionless brake term)
    brake_rot_divisor: float = 2.0         # rot = v_b / 2
    spiral_switch_m: float = 2.0           # D_S
    spiral_switch_frontal: bool = True     # paper: frontal closest; final code: closest of all
    max_adv_mps: float = 0.8               # V_max
    spiral_v0_mps: float = 0.5
    spiral_w0_radps: float = 3.0
    spiral_v_step_mps: float = 0.0025
    spiral_v_max_mps: float = 1.0
    spiral_w_step_radps: float = 0.01      # linear decay per cycle (paper)
    spiral_w_decay: float = 1.0            # multiplicative decay per cycle (final: 0.994)
    spiral_reset_v_mps: float = 0.1
    spiral_reset_w_radps: float = 4.0
    turn_clear_margin_m: float = 0.1       # clear when frontal closest > D_T + 0.1
    turn_slow_radps: float = 0.6
    turn_fast_radps: float = 3.0
    turn_fast_prob: float = 0.3
    stuck_cycles: int = 100
    stuck_rot_radps: float = 1.0
    follow_band: FollowBand = FollowBand(0.6, 0.75, 0.15, 0.0)
    follow_far: FollowBand = FollowBand(0.75, math.inf, 0.15, 0.2)
    follow_close: FollowBand = FollowBand(0.5, 0.61, 0.15, 0.2)
    follow_fallback_adv_mps: float = 0.6
    frontal_half_angle_rad: float = math.pi / 4
    range_max_m: float = 12.0
    bin_rad: float = 0.01
    isolation_radius_m: float = 0.2
    range_metric: str = "planar"

    def __post_init__(self) -> None:
        check_numbers(self, nonnegative=("spiral_w_step_radps", "turn_fast_prob",
                                         "spiral_v_step_mps"))
        if not 0.0 <= self.turn_fast_prob <= 1.0 or not 0.0 < self.spiral_w_decay <= 1.0:
            raise ConfigError("SweepParams: turn_fast_prob must be in [0, 1] and "
                              "spiral_w_decay in (0, 1]")
        if self.range_metric not in METRICS:
            raise ConfigError(f"SweepParams.range_metric must be one of {sorted(METRICS)}")


PAPER = SweepParams()
FINAL = replace(
    PAPER, spiral_switch_frontal=False, spiral_v0_mps=0.6, spiral_w0_radps=1.8,
    spiral_v_max_mps=1.2, spiral_w_step_radps=0.0, spiral_w_decay=1.0 - 0.03 / 5,
    spiral_reset_v_mps=0.6, spiral_reset_w_radps=1.8,
    follow_band=FollowBand(0.65, 0.8, 0.55, 0.0), follow_far=FollowBand(0.8, math.inf, 0.27, 1.5),
    follow_close=FollowBand(0.48, 0.65, 0.27, 2.2))
PRESETS = {"paper": PAPER, "final": FINAL}


@dataclass(frozen=True)
class SweepCommand:
    """The FSM's output for one scan."""

    state: str
    vx: float
    vy: float
    wz: float


@dataclass(frozen=True)
class _Nearest:
    """Closest point of a set: its range and whether it lies to the left."""

    range_m: float = math.inf
    left: bool = False


def nearest_points(cloud: np.ndarray, p: SweepParams) -> tuple[_Nearest, _Nearest]:
    """The nearest point overall and ahead after the original preprocessing
    (:func:`shared.lidar_filters.preprocess`: range cap, closest point per bin,
    isolation filter), with each distance and bearing computed once and the isolation
    filter's verdict worked out only where it can change the answer."""
    planar = planar_ranges(cloud)
    capped = planar < p.range_max_m
    cloud, planar = cloud[capped], planar[capped]
    dist = planar if p.range_metric == "planar" else METRICS[p.range_metric](cloud)
    bearings = azimuth(cloud)
    winners = bin_winners(bearings, dist, p.bin_rad)
    pts, ranges, bearings = cloud[winners], dist[winners], bearings[winners]
    frontal = np.abs(bearings) < p.frontal_half_angle_rad
    kept = _not_isolated(pts, ranges, frontal, p.isolation_radius_m)
    return _nearest(ranges, bearings, kept), _nearest(ranges, bearings, kept & frontal)


def _not_isolated(points: np.ndarray, ranges: np.ndarray, frontal: np.ndarray,
                  radius_m: float) -> np.ndarray:
    """The points the isolation filter keeps, among those that could be the nearest
    overall or ahead; any other point is left out unchecked, as it cannot be either.

    A point with a close neighbour in the array is kept at once; one without is
    compared with every point only if it is no farther than the nearest point kept so
    far (overall, or ahead if it lies ahead), ties included, so the nearest survivor,
    the first of equals, is what the filtered scan would give.
    """
    if len(points) < 2:
        return np.zeros(len(points), dtype=bool)
    x, y, r2 = points[:, 0], points[:, 1], radius_m * radius_m
    kept = adjacent_close(x, y, r2)
    nearest = ranges[kept].min(initial=math.inf)
    nearest_ahead = ranges[kept & frontal].min(initial=math.inf)
    unsure = np.flatnonzero(~kept & ((ranges <= nearest)
                                     | (frontal & (ranges <= nearest_ahead))))
    if len(unsure):
        kept[unsure] = has_neighbour(x, y, unsure, r2)
    return kept


def _nearest(ranges: np.ndarray, bearings: np.ndarray, mask: np.ndarray | None = None
             ) -> _Nearest:
    if mask is not None:
        ranges, bearings = ranges[mask], bearings[mask]
    if len(ranges) == 0:
        return _Nearest()
    i = int(np.argmin(ranges))
    return _Nearest(float(ranges[i]), bool(bearings[i] > 0.0))


@dataclass
class SweepController:
    """The FSM with its memory (spiral speeds, turn speed, stuck counter)."""

    params: SweepParams
    rng: np.random.Generator
    state: str = "SPIRAL"
    spiral_v_mps: float = field(init=False)
    spiral_w_radps: float = field(init=False)
    turn_rot_radps: float = field(init=False)
    stuck: int = 0

    def __post_init__(self) -> None:
        self.spiral_v_mps = self.params.spiral_v0_mps
        self.spiral_w_radps = self.params.spiral_w0_radps
        self.turn_rot_radps = self.params.turn_slow_radps

    def step(self, points: np.ndarray) -> SweepCommand:
        """Decide from one scan (``(N, 3)`` robot-frame points)."""
        closest, front = nearest_points(np.asarray(points, dtype=float), self.params)
        handler = {"SPIRAL": self._spiral, "TURN": self._turn, "FORWARD": self._forward,
                   "FOLLOW_WALL": self._follow_wall}[self.state]
        state, vx, wz = handler(closest, front)
        self.state = state
        # the original's hard brake can ask for more than any base turns (and than the
        # key table carries); the base clamps far below this anyway
        wz = max(-YAW_RATE_MAX_RADPS, min(YAW_RATE_MAX_RADPS, wz))
        return SweepCommand(state, vx, 0.0, wz)

    def _spiral(self, closest: _Nearest, front: _Nearest) -> tuple[str, float, float]:
        p = self.params
        if closest.range_m < p.turn_trigger_m:
            self.spiral_v_mps, self.spiral_w_radps = p.spiral_reset_v_mps, p.spiral_reset_w_radps
            return "TURN", 0.0, 0.0
        self.spiral_v_mps = min(self.spiral_v_mps + p.spiral_v_step_mps, p.spiral_v_max_mps)
        if p.spiral_w_step_radps > 0:
            self.spiral_w_radps = max(self.spiral_w_radps - p.spiral_w_step_radps, 0.0)
        elif self.spiral_w_radps > 0:
            self.spiral_w_radps *= p.spiral_w_decay
        return "SPIRAL", self.spiral_v_mps, -self.spiral_w_radps  # clockwise spiral

    def _turn(self, closest: _Nearest, front: _Nearest) -> tuple[str, float, float]:
        p = self.params
        if front.range_m > p.turn_trigger_m + p.turn_clear_margin_m:
            # the speed for the *next* TURN episode, as the original chose it on exit
            fast = self.rng.random() < p.turn_fast_prob
            self.turn_rot_radps = p.turn_fast_radps if fast else p.turn_slow_radps
            self.stuck = 0
            follow = self.rng.random() < 0.5
            return ("FOLLOW_WALL" if follow else "FORWARD"), p.max_adv_mps, 0.0
        self.stuck += 1
        if self.stuck >= p.stuck_cycles:
            return "TURN", 0.0, -p.stuck_rot_radps  # forced escape: always clockwise
        # turn away from the obstacle: clockwise if it is on the left
        return "TURN", 0.0, (-self.turn_rot_radps if front.left else self.turn_rot_radps)

    def _forward(self, closest: _Nearest, front: _Nearest) -> tuple[str, float, float]:
        p = self.params
        far = front if p.spiral_switch_frontal else closest
        if far.range_m > p.spiral_switch_m:
            return "SPIRAL", 0.0, 0.0
        span = p.turn_trigger_m - p.min_threshold_m
        if front.range_m > p.turn_trigger_m:
            return "FORWARD", min(p.max_adv_mps, (front.range_m - p.min_threshold_m)
                                  * p.max_adv_mps / span), 0.0
        brake = min(p.brake_max, (p.turn_trigger_m - front.range_m) * p.brake_max / span)
        return "TURN", 0.0, -brake / p.brake_rot_divisor  # clockwise, one cycle

    def _follow_wall(self, closest: _Nearest, front: _Nearest) -> tuple[str, float, float]:
        p, r = self.params, closest.range_m
        band, far, close = p.follow_band, p.follow_far, p.follow_close
        if band.low_m <= r < band.high_m:
            return "FOLLOW_WALL", band.adv_mps, 0.0
        if r > far.low_m:  # too far: steer toward the wall
            return "FOLLOW_WALL", far.adv_mps, (far.rot_radps if closest.left
                                                else -far.rot_radps)
        if close.low_m < r < close.high_m:  # too close: steer away
            return "FOLLOW_WALL", close.adv_mps, (-close.rot_radps if closest.left
                                                  else close.rot_radps)
        return "FORWARD", p.follow_fallback_adv_mps, 0.0


class SweepPlugin:
    """The FSM as a plug-in: paced by the LiDAR, it filters the raw points itself."""

    needs = ("lidar",)

    def __init__(self, params: SweepParams, rng: np.random.Generator, world: object = None
                 ) -> None:
        self.fsm = SweepController(params, rng)  # reactive: it needs no map

    def step(self, obs: Observation) -> Command:
        c = self.fsm.step(obs.raw_points)
        return Command(c.vx, c.vy, c.wz, state=c.state)


SWEEP = ControllerKind("sweep", PRESETS, built_in(SweepPlugin), default_preset="paper",
                       summary="the original reactive sweeping FSM (Chocachocha)")
