"""Following a path of waypoints with an omnidirectional base: how fast, and where to.

Pure functions shared by the controllers that follow routed paths. A corner is taken at
the speed from which the turn swings at most a slack wide; the speed ahead of it is the
fastest from which the base can still slow to it; the command is the world velocity
toward a point a look-ahead along the path, changed by at most the acceleration each
period and given in the robot frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from shared.config import check_numbers
from shared.schedule import CONTROL_PERIOD_S

STOP_SPEED_MPS = 0.06  # at the path's last point
LOOK_AHEAD = 6         # waypoints looked at for the speed to meet their corners
SAME_M = 0.01          # waypoints this close are one corner


@dataclass(frozen=True)
class SpeedLimits:
    """The path follower's speed, acceleration and corner slack."""

    max_speed_mps: float = 1.45         # below the base's 1.5 m/s
    accel_mps2: float = 1.8             # below the base's 2 m/s^2
    corner_slack_m: float = 0.02        # how far a corner taken at speed may swing wide
    period_s: float = CONTROL_PERIOD_S  # the command's period (two of them: its latency)

    def __post_init__(self) -> None:
        check_numbers(self)


@dataclass(frozen=True)
class Following:
    """How a controller follows a routed path at one heading, and stops short of what
    its map lacks: the settings ``plan`` and ``crossing`` share."""

    speed: SpeedLimits = field(default_factory=SpeedLimits)
    lookahead_m: float = 0.2
    heading_gain_per_s: float = 3.0
    max_turn_radps: float = 2.0
    align_rad: float = 0.05        # the first turn, in place, ends this near the heading
    unmapped_m: float = 0.08       # a scan point this far from every mapped edge is unexpected
    stop_margin_m: float = 0.06    # the body stops this far short of the unexpected
    detour_after_s: float = 0.5    # stopped this long: the path goes round what stops it

    def __post_init__(self) -> None:
        check_numbers(self)

    def turn_radps(self, error_rad: float) -> float:
        """The yaw rate that brings the heading error ``error_rad`` to zero."""
        return float(np.clip(self.heading_gain_per_s * error_rad, -self.max_turn_radps,
                             self.max_turn_radps))


def corner_speed(into: np.ndarray, out: np.ndarray | None, lim: SpeedLimits) -> float:
    """The speed at which a turn from ``into`` to ``out`` swings at most the slack wide.

    Turning a velocity v through an angle a drifts about v^2 h / accel off the path
    (h = sin(a/2)) while the velocity turns, plus v h L while the command is on its way
    (L: two periods); the speed solves v^2 h / accel + v h L = slack.
    """
    if out is None:
        return STOP_SPEED_MPS
    norms = float(np.linalg.norm(into) * np.linalg.norm(out))
    if norms < 1e-12:
        return lim.max_speed_mps
    cos = float(np.clip(np.dot(into, out) / norms, -1.0, 1.0))
    h = math.sqrt(max(0.0, (1.0 - cos) / 2.0))
    if h < 1e-6:
        return lim.max_speed_mps
    a, b = h / lim.accel_mps2, h * 2 * lim.period_s
    v = (-b + math.sqrt(b * b + 4 * a * lim.corner_slack_m)) / (2 * a)
    return max(STOP_SPEED_MPS, min(lim.max_speed_mps, v))


def speed_limit(points: list[tuple[float, float]], k: int, to_target_m: float,
                speed_now_mps: float, arrive_m: float, lim: SpeedLimits) -> float:
    """The fastest speed toward ``points[k]`` from which every corner of the next few
    metres of path can still be slowed to. Waypoints closer than ``SAME_M`` to the one
    before count as one: a corner split over two nearly equal points is still a corner."""
    ahead_pts = [np.asarray(points[k - 1], float)]
    for q in points[k:k + 4 * LOOK_AHEAD]:
        q = np.asarray(q, float)
        if np.linalg.norm(q - ahead_pts[-1]) >= SAME_M or len(ahead_pts) == 1:
            ahead_pts.append(q)
    limit, ahead = lim.max_speed_mps, to_target_m
    late = speed_now_mps * lim.period_s + arrive_m
    last = len(ahead_pts) - 1 if k + 4 * LOOK_AHEAD >= len(points) else None
    for j in range(1, min(1 + LOOK_AHEAD, len(ahead_pts))):
        here = ahead_pts[j]
        nxt = ahead_pts[j + 1] - here if j + 1 < len(ahead_pts) else None
        if nxt is None and last is None:
            break  # beyond what was looked at: no stop assumed
        corner = corner_speed(here - ahead_pts[j - 1], nxt, lim)
        limit = min(limit, math.sqrt(corner ** 2 + 2 * lim.accel_mps2 * max(0.0, ahead - late)))
        if nxt is None or ahead > 2.0:
            break
        ahead += float(np.linalg.norm(nxt))
    return limit


def passed(prev: np.ndarray, target: np.ndarray, here: np.ndarray, arrive_m: float,
           beside_m: float = 0.1) -> bool:
    """Whether ``here`` has reached ``target`` on the way from ``prev``: within
    ``arrive_m`` of it, or past the line through it across the segment and within
    ``beside_m`` of the path (a period's travel at speed is longer than ``arrive_m``)."""
    gap = here - target
    if float(np.linalg.norm(gap)) < arrive_m:
        return True
    seg = target - prev
    length = float(np.linalg.norm(seg))
    if length < 1e-9:
        return False
    u = seg / length
    return float(np.dot(gap, u)) >= 0.0 and abs(float(u[0] * gap[1] - u[1] * gap[0])) < beside_m


def toward_path(prev: np.ndarray, target: np.ndarray, here: np.ndarray, lookahead_m: float,
                speed_mps: float, period_s: float) -> np.ndarray:
    """The world velocity toward the point ``lookahead_m`` past ``here``'s projection
    on the segment ``prev -> target`` (never past ``target``), at ``speed_mps``."""
    seg = target - prev
    length = float(np.linalg.norm(seg))
    u = seg / length if length > 1e-9 else np.zeros(2)
    along = float(np.clip(np.dot(here - prev, u), 0.0, length))
    gap = prev + u * min(length, along + lookahead_m) - here
    dist = float(np.linalg.norm(gap))
    return gap / dist * min(speed_mps, dist / period_s) if dist > 1e-9 else gap


def accelerated(v: np.ndarray, want: np.ndarray, accel_mps2: float, period_s: float) -> np.ndarray:
    """``v`` moved toward ``want`` by at most one period's acceleration."""
    dv = want - v
    step = accel_mps2 * period_s
    size = float(np.linalg.norm(dv))
    return v + (dv * step / size if size > step else dv)


def robot_frame(v_world: np.ndarray, yaw: float) -> tuple[float, float]:
    """A world-frame planar velocity in the frame of a robot at heading ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    return c * float(v_world[0]) + s * float(v_world[1]), \
        -s * float(v_world[0]) + c * float(v_world[1])
