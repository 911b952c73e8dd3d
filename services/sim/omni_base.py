"""The omnidirectional base's motor driver: command mux, watchdog and rate limits.

Pure logic with no physics: it turns timestamped commands from several sources
into the velocity setpoint the wheels track at each physics step, the way a
twist mux feeding a motor controller does on a real robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from shared.config import check_numbers
from shared.robot import TOP_SPEED_MPS, Twist
from shared.schedule import CONTROL_PERIOD_S

SOURCES = ("teleop", "auto")  # highest priority first
STILL = Twist()


@dataclass(frozen=True)
class BaseLimits:
    """Speed, acceleration and watchdog settings of the base (robot frame)."""

    max_linear_mps: float = TOP_SPEED_MPS
    max_angular_radps: float = 4.0
    accel_linear_mps2: float = 2.0
    accel_angular_radps2: float = 8.0
    brake_linear_mps2: float = 8.0
    brake_angular_radps2: float = 24.0
    teleop_timeout_s: float = 0.5   # a person's joystick may pause briefly
    auto_timeout_s: float = 2.5 * CONTROL_PERIOD_S  # 0.25 s: two and a half periods

    def __post_init__(self) -> None:
        check_numbers(self)

    def timeout_s(self, source: str) -> float:
        """How long a command from ``source`` stays fresh."""
        return self.teleop_timeout_s if source == "teleop" else self.auto_timeout_s

    @property
    def stop_time_s(self) -> float:
        """Longest time the watchdog brake takes from top speed to standstill."""
        return max(self.max_linear_mps / self.brake_linear_mps2,
                   self.max_angular_radps / self.brake_angular_radps2)


@dataclass
class _Latest:
    twist: Twist
    received_t: float


def _approach(current: float, target: float, max_step: float) -> float:
    return current + max(-max_step, min(max_step, target - current))


@dataclass
class OmniBase:
    """Arbitrates sources (teleop over auto), clamps, and rate-limits the setpoint.

    A source counts while its last command is younger than its timeout
    (sim time, measured from reception). With no fresh source the base brakes to
    zero at the brake limits, which stop it from top speed within ``stop_time_s``.
    """

    limits: BaseLimits = field(default_factory=BaseLimits)
    setpoint: Twist = field(default_factory=Twist)
    stopped: bool = False  # emergency stop: brake and ignore every source until released
    _latest: dict[str, _Latest] = field(default_factory=dict)

    def command(self, source: str, twist: Twist, now_s: float,
                stamp_s: float | None = None) -> bool:
        """Record a command from ``source`` received at sim time ``now_s``.

        A command stamped (``stamp_s`` > 0) more than the source's timeout before
        ``now_s`` is stale and ignored; returns whether the command was taken.
        Unstamped commands (no stamp, or 0) count from their reception.
        """
        if source not in SOURCES:
            raise ValueError(f"unknown command source {source!r}; use one of {SOURCES}")
        if not all(math.isfinite(v) for v in (twist.vx, twist.vy, twist.wz)):
            raise ValueError(f"non-finite command {twist}")
        if stamp_s is not None and stamp_s > 0 and \
                now_s - stamp_s >= self.limits.timeout_s(source):
            return False
        self._latest[source] = _Latest(self.clamp(twist), now_s)
        return True

    def forget(self, source: str) -> None:
        """Drop a source at once (its publisher is known to be gone): the base brakes now."""
        self._latest.pop(source, None)

    def clamp(self, twist: Twist) -> Twist:
        """Scale the linear part into the speed disc and clip the yaw rate."""
        lim = self.limits
        speed = math.hypot(twist.vx, twist.vy)
        scale = lim.max_linear_mps / speed if speed > lim.max_linear_mps else 1.0
        wz = max(-lim.max_angular_radps, min(lim.max_angular_radps, twist.wz))
        return Twist(twist.vx * scale, twist.vy * scale, wz)

    def emergency_stop(self, engaged: bool) -> None:
        """Latch (True) or release (False) the emergency stop; releasing keeps the base still
        until a source sends a new command."""
        if engaged != self.stopped:
            self._latest.clear()
        self.stopped = engaged

    def active_source(self, now_s: float) -> str | None:
        """The highest-priority source whose last command is still fresh (none while stopped)."""
        if self.stopped:
            return None
        for source in SOURCES:
            latest = self._latest.get(source)
            if latest is not None and now_s - latest.received_t < self.limits.timeout_s(source):
                return source
        return None

    def target(self, now_s: float) -> Twist:
        source = self.active_source(now_s)
        return self._latest[source].twist if source else STILL

    def step(self, now_s: float, dt_s: float) -> Twist:
        """Advance the setpoint by ``dt_s`` toward the arbitrated target and return it."""
        source = self.active_source(now_s)
        target = self._latest[source].twist if source else STILL
        cur = self.setpoint
        if cur == target:  # at the target already: nothing to ramp (the common case)
            return cur
        lim = self.limits
        braking = source is None
        lin = (lim.brake_linear_mps2 if braking else lim.accel_linear_mps2) * dt_s
        ang = (lim.brake_angular_radps2 if braking else lim.accel_angular_radps2) * dt_s
        dvx, dvy = target.vx - cur.vx, target.vy - cur.vy
        norm = math.hypot(dvx, dvy)
        k = min(1.0, lin / norm) if norm > 0 else 0.0
        self.setpoint = Twist(cur.vx + k * dvx, cur.vy + k * dvy,
                              _approach(cur.wz, target.wz, ang))
        return self.setpoint
