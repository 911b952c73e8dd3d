"""What every engine's simulator shares: its settings, the base's driver and the odometry.

An engine moves the robot's body and finds its contacts (PyBullet's solver in
:mod:`services.sim.simulator`, exact geometry in :mod:`services.sim.kinematic`); the
commands, the base's limits and ramps, sim time and the odometry are the same code here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from services.sim.odometry import Odometry, OdometryNoise
from services.sim.omni_base import BaseLimits, OmniBase
from shared.config import ConfigError, doc
from shared.geometry import Pose2D, wrap_angle
from shared.robot import RobotConfig, RobotState, Twist
from shared.schedule import TICK_HZ
from shared.seeding import stream
from shared.world import World


@dataclass(frozen=True)
class SimConfig:
    """Physics and publishing rates plus the robot, base and odometry models."""

    physics_hz: int = doc(120, "physics steps per sim second (240: the first, finer step)")
    tick_hz: int = doc(TICK_HZ, "state messages (clock, pose, odom) per sim second")
    robot: RobotConfig = field(default_factory=RobotConfig)
    limits: BaseLimits = field(default_factory=BaseLimits)
    odometry: OdometryNoise = field(default_factory=OdometryNoise)

    def __post_init__(self) -> None:
        if self.physics_hz <= 0 or self.tick_hz <= 0 or self.physics_hz % self.tick_hz:
            raise ConfigError(f"physics_hz ({self.physics_hz}) must be a positive multiple "
                             f"of tick_hz ({self.tick_hz})")

    @property
    def substeps(self) -> int:
        return self.physics_hz // self.tick_hz


class DrivenRobot:
    """One robot in one world, driven through its base; an engine adds :meth:`tick`
    (``1 / tick_hz`` of sim time) and :meth:`observe`."""

    def __init__(self, world: World, config: SimConfig | None = None, seed: int = 0,
                 start: Pose2D | None = None) -> None:
        self.world = world
        self.config = config or SimConfig()
        self.start = start or world.start.pose
        self.base = OmniBase(self.config.limits)
        self.odometry = Odometry(self.config.odometry, stream(seed, "odometry"))
        self.steps = 0
        self.contacts = 0
        self._touching = False
        self._pose = self.start
        self.odometry_on = True  # off when nobody reads odometry (its own random stream)

    @property
    def t(self) -> float:
        """Sim time in seconds, derived from the step count (never accumulated)."""
        return self.steps / self.config.physics_hz

    @property
    def next_tick_t(self) -> float:
        """Sim time after the next tick."""
        return (self.steps + self.config.substeps) / self.config.physics_hz

    def command(self, source: str, twist: Twist, stamp_s: float | None = None) -> bool:
        """Feed a command from ``source`` ("teleop" or "auto") now; False if it was stale."""
        return self.base.command(source, twist, self.t, stamp_s)

    def emergency_stop(self, engaged: bool) -> None:
        """Latch or release the base's emergency stop."""
        self.base.emergency_stop(engaged)

    def forget_source(self, source: str) -> None:
        """The publisher of ``source`` is gone (its liveliness token vanished)."""
        self.base.forget(source)

    def _dead_reckon(self, pose: Pose2D) -> Pose2D:
        """Feed the tick's motion (the last pose inverted, composed with ``pose``: the
        arithmetic of Pose2D.inverse and .compose without the objects) to the odometry."""
        last = self._pose
        c, s = math.cos(last.yaw), math.sin(last.yaw)
        ix, iy, iyaw = -c * last.x - s * last.y, s * last.x - c * last.y, wrap_angle(-last.yaw)
        c, s = math.cos(iyaw), math.sin(iyaw)
        return self.odometry.update(ix + c * pose.x - s * pose.y, iy + s * pose.x + c * pose.y,
                                    wrap_angle(iyaw + pose.yaw), 1.0 / self.config.tick_hz)

    def _state(self, pose: Pose2D, velocity: Twist, odom_pose: Pose2D,
               contact_xy: tuple[float, float] | None) -> RobotState:
        return RobotState(self.t, pose, velocity, odom_pose, Twist(*self.odometry.velocity),
                          contact_xy, self.contacts, self.base.active_source(self.t) or "")

    def close(self) -> None:
        """Release what the engine holds (nothing, unless it says otherwise)."""

    def __enter__(self) -> DrivenRobot:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
