"""One gate for every remote driver: the same clamp and the same freshness for all of them.

The web view's pages, Foxglove's Teleop panels and ROS 2's ``/cmd_vel`` all drive the
robot through ``cmd/teleop``; each of them passes its commands through a
:class:`TeleopGate`, so no client of any of them can command more than a page may
(speeds clamped to :class:`TeleopLimits`), and a source that goes quiet while driving
(``hold_s``) or goes away gets a zero command at once, without waiting for the base's
own timeout. The e-stop is the base's: it wins over every source alike. Pure: time is
passed in.
"""

from __future__ import annotations

from collections.abc import Hashable
from dataclasses import dataclass, field

from shared.config import check_numbers, doc
from shared.robot import TELEOP_FAST, Twist


@dataclass(frozen=True)
class TeleopLimits:
    """How fast a remote driver may command the robot, and how soon silence stops it."""

    max_linear_mps: float = doc(TELEOP_FAST[0], "fastest linear speed a remote driver may "
                                "command")
    max_angular_radps: float = doc(TELEOP_FAST[1], "fastest yaw rate a remote driver may "
                                   "command")
    hold_s: float = doc(0.3, "a driving source silent this long is stopped (pages and "
                        "panels send at 10 Hz)")

    def __post_init__(self) -> None:
        check_numbers(self)


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


@dataclass
class TeleopGate:
    """Which sources are driving, and the clamped command each of their messages makes."""

    limits: TeleopLimits = field(default_factory=TeleopLimits)
    driving: dict[Hashable, float] = field(default_factory=dict)  # source -> last command
    clamped: int = 0  # commands that asked for more than the limits

    def command(self, source: Hashable, vx: float, vy: float, wz: float, now_s: float) -> Twist:
        """The command to send for ``source``'s (already range-checked) velocity."""
        lin, ang = self.limits.max_linear_mps, self.limits.max_angular_radps
        twist = Twist(_clamp(vx, lin), _clamp(vy, lin), _clamp(wz, ang))
        if twist != Twist(vx, vy, wz):
            self.clamped += 1
        if twist.is_zero():
            self.driving.pop(source, None)
        else:
            self.driving[source] = now_s
        return twist

    def disconnect(self, source: Hashable) -> Twist | None:
        """``source`` went away: a stop if it was driving."""
        return Twist() if self.driving.pop(source, None) is not None else None

    def disconnect_all(self) -> Twist | None:
        """Every source went away (the bridge is stopping): a stop if any was driving."""
        driving, self.driving = self.driving, {}
        return Twist() if driving else None

    def tick(self, now_s: float) -> Twist | None:
        """A stop for sources that went quiet while driving."""
        quiet = [s for s, last in self.driving.items() if now_s - last > self.limits.hold_s]
        for source in quiet:
            del self.driving[source]
        return Twist() if quiet else None
