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

from shared.config import doc
from shared.messages import MessageError, VelocityCommand
from shared.robot import TELEOP_SLOW, Twist
from shared.teleop_gate import TeleopGate, TeleopLimits


@dataclass(frozen=True)
class PageTeleopConfig(TeleopLimits):
    """Limits and timing of page teleoperation (every remote driver's), and the size of a
    page's message."""

    max_message_bytes: int = doc(512, "longer page messages are malformed")


@dataclass(frozen=True)
class Command:
    """A velocity for ``cmd/teleop``."""

    twist: Twist


@dataclass(frozen=True)
class Estop:
    """A latch or release for ``cmd/estop``."""

    engaged: bool


Output = Command | Estop


@dataclass
class PageTeleop:
    """The pages' messages, through the gate every remote driver passes
    (:class:`shared.teleop_gate.TeleopGate`)."""

    config: PageTeleopConfig = field(default_factory=PageTeleopConfig)
    malformed: int = 0
    gate: TeleopGate = field(init=False)

    def __post_init__(self) -> None:
        self.gate = TeleopGate(self.config)

    @property
    def driving(self) -> dict:
        return self.gate.driving

    def _parse(self, text: str | bytes) -> Estop | tuple[float, float, float] | None:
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
            vx, vy, wz = (VelocityCommand.check_field(k, data.get(k)) for k in ("vx", "vy", "wz"))
        except MessageError:
            return None
        return vx, vy, wz

    def handle(self, page: int, text: str | bytes, now_s: float) -> Output | None:
        """One message from ``page``: the output it makes, or None (malformed: counted)."""
        out = self._parse(text)
        if out is None:
            self.malformed += 1
            return None
        if isinstance(out, Estop):
            return out
        return Command(self.gate.command(page, *out, now_s))

    def disconnect(self, page: int) -> Output | None:
        """The page went away: a stop if it was driving."""
        return _command(self.gate.disconnect(page))

    def disconnect_all(self) -> Output | None:
        """Every page went away (the viewer is stopping): a stop if any was driving."""
        return _command(self.gate.disconnect_all())

    def tick(self, now_s: float) -> Output | None:
        """A stop for pages that went quiet while driving."""
        return _command(self.gate.tick(now_s))

    def limits(self) -> dict:
        """The speeds the page offers (slow keys, Shift for fast), from the terminal teleop's."""
        return {"slow": list(TELEOP_SLOW), "fast": [self.config.max_linear_mps,
                                              self.config.max_angular_radps]}


def _command(twist: Twist | None) -> Command | None:
    return None if twist is None else Command(twist)
