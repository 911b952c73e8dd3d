"""Linux joystick events to a velocity command, with the original JoystickPublish mapping.

A ``/dev/input/jsN`` device delivers 8-byte records: time (ms, uint32), value (int16),
type (1 button, 2 axis; 0x80 marks the initial state) and number. The original mapped
axis 1 to advance (+-800 mm/s, inverted, dead zone 80), axis 0 to side (+-800 mm/s,
inverted, dead zone 80) and axis 3 to rotate (+-2 rad/s, dead zone 0.1), in its frame
(x right, rotation clockwise); here side is REP-103 ``vy`` (left) and ``wz = -rotate``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

from shared.config import ConfigError
from shared.robot import Twist

EVENT = struct.Struct("<IhBB")  # time_ms, value, type, number
BUTTON, AXIS, INITIAL = 0x01, 0x02, 0x80
FULL_SCALE = 32767


@dataclass(frozen=True)
class AxisMap:
    """One stick axis: its number, output at full deflection (SI), dead zone, sign."""

    axis: int
    full_scale: float
    dead_zone: float
    inverted: bool = False

    def __post_init__(self) -> None:
        if self.axis < 0 or self.full_scale <= 0 or not 0 <= self.dead_zone < self.full_scale:
            raise ConfigError(f"AxisMap {self}: need axis >= 0 and 0 <= dead_zone < full_scale")

    def value(self, raw: int) -> float:
        v = raw / FULL_SCALE * self.full_scale * (-1.0 if self.inverted else 1.0)
        return 0.0 if abs(v) < self.dead_zone else v


@dataclass(frozen=True)
class JoystickConfig:
    """The original's axis mapping, in m/s and rad/s, and an optional dead-man button."""

    advance: AxisMap = AxisMap(1, 0.8, 0.08, inverted=True)
    side: AxisMap = AxisMap(0, 0.8, 0.08, inverted=True)
    rotate: AxisMap = AxisMap(3, 2.0, 0.1)
    deadman_button: int = -1  # -1: none; else commands only while this button is held


@dataclass
class JoystickState:
    """The sticks and buttons as the events left them."""

    config: JoystickConfig = field(default_factory=JoystickConfig)
    axes: dict[int, int] = field(default_factory=dict)
    buttons: dict[int, int] = field(default_factory=dict)

    def apply(self, record: bytes) -> None:
        """Take one 8-byte event record."""
        _, value, kind, number = EVENT.unpack(record)
        if kind & ~INITIAL == AXIS:
            self.axes[number] = value
        elif kind & ~INITIAL == BUTTON:
            self.buttons[number] = value

    def reset(self) -> None:
        self.axes.clear()
        self.buttons.clear()

    def command(self) -> Twist:
        """The commanded velocity now (zero inside the dead zones or without the dead man)."""
        c = self.config
        if c.deadman_button >= 0 and not self.buttons.get(c.deadman_button):
            return Twist()
        rot = c.rotate.value(self.axes.get(c.rotate.axis, 0))
        return Twist(c.advance.value(self.axes.get(c.advance.axis, 0)),
                     c.side.value(self.axes.get(c.side.axis, 0)), -rot)
