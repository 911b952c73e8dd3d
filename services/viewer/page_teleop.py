"""Driving from the page: page messages in, base commands out (pure: time is passed in).

A page sends ``{"op": "cmd", "vx": .., "vy": .., "wz": ..}`` at 10 Hz while a key
or stick is held, a zero command on release, and ``{"op": "estop", "engaged":
true|false}`` for the STOP button. The page stops itself on release, blur and
close; this gate adds two server-side stops that do not rely on the page: a
page that goes quiet while driving (``hold_s``) and a page that disconnects
while driving both get a zero command at once. The base's own timeout stays the
last line of defence. Anything malformed is counted and ignored.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

from shared.config import check_numbers, doc
from shared.messages import MessageError, VelocityCommand
from shared.robot import TELEOP_FAST, TELEOP_SLOW, Twist


@dataclass(frozen=True)
class PageTeleopConfig:
    """Limits and timing of page teleoperation."""

    max_linear_mps: float = doc(TELEOP_FAST[0], "fastest linear speed a page may command")
    max_angular_radps: float = doc(TELEOP_FAST[1], "fastest yaw rate a page may command")
    hold_s: float = doc(0.3, "a driving page silent this long is stopped (it sends at 10 Hz)")
    max_message_bytes: int = doc(512, "longer page messages are malformed")

    def __post_init__(self) -> None:
        check_numbers(self)


@dataclass(frozen=True)
class Command:
    """A velocity for ``cmd/teleop``."""

    twist: Twist


@dataclass(frozen=True)
class Estop:
    """A latch or release for ``cmd/estop``."""

    engaged: bool


Output = Command | Estop


def _clamp(value: float, limit: float) -> float:
    return max(-limit, min(limit, value))


@dataclass
class PageTeleop:
    """Which pages are driving, and the commands their messages make."""

    config: PageTeleopConfig = field(default_factory=PageTeleopConfig)
    malformed: int = 0
    driving: dict[int, float] = field(default_factory=dict)  # page -> time of its last command

    def _parse(self, text: str | bytes) -> Output | None:
        if len(text) > self.config.max_message_bytes:
            return None
        try:
            data = json.loads(text)
        except (ValueError, RecursionError):  # UnicodeDecodeError is a ValueError
            return None
        if not isinstance(data, dict):
            return None
        if data.get("op") == "estop" and isinstance(data.get("engaged"), bool):
            return Estop(data["engaged"])
        if data.get("op") != "cmd":
            return None
        try:  # the bus's range rules: a 400-digit integer is malformed, not an overflow
            values = [VelocityCommand.check_field(k, data.get(k)) for k in ("vx", "vy", "wz")]
        except MessageError:
            return None
        lin, ang = self.config.max_linear_mps, self.config.max_angular_radps
        return Command(Twist(_clamp(values[0], lin), _clamp(values[1], lin),
                             _clamp(values[2], ang)))

    def handle(self, page: int, text: str | bytes, now_s: float) -> Output | None:
        """One message from ``page``: the output it makes, or None (malformed: counted)."""
        out = self._parse(text)
        if out is None:
            self.malformed += 1
            return None
        if isinstance(out, Command):
            if out.twist.is_zero():
                self.driving.pop(page, None)
            else:
                self.driving[page] = now_s
        return out

    def disconnect(self, page: int) -> Output | None:
        """The page went away: a stop if it was driving."""
        return Command(Twist()) if self.driving.pop(page, None) is not None else None

    def disconnect_all(self) -> Output | None:
        """Every page went away (the viewer is stopping): a stop if any was driving."""
        driving, self.driving = self.driving, {}
        return Command(Twist()) if driving else None

    def tick(self, now_s: float) -> Output | None:
        """A stop for pages that went quiet while driving."""
        quiet = [p for p, last in self.driving.items() if now_s - last > self.config.hold_s]
        for page in quiet:
            del self.driving[page]
        return Command(Twist()) if quiet else None

    def limits(self) -> dict:
        """The speeds the page offers (slow keys, Shift for fast), from the terminal teleop's."""
        return {"slow": list(TELEOP_SLOW), "fast": [self.config.max_linear_mps,
                                              self.config.max_angular_radps]}
