"""The PyBullet simulation of the OmniRobot in a world: physics, base, odometry, contacts.

The robot body rides on two prismatic joints and one revolute joint (x, y, yaw)
whose velocity motors track the base setpoint, so it moves exactly as an ideal
omnidirectional base commands while walls and boxes stop it physically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from services.core.scene import build_scene, pb
from services.sim.odometry import Odometry, OdometryNoise
from services.sim.omni_base import BaseLimits, OmniBase
from shared.config import ConfigError, doc
from shared.geometry import Pose2D, wrap_angle
from shared.robot import RobotConfig, RobotState, Twist
from shared.schedule import TICK_HZ
from shared.seeding import stream
from shared.world import World

ROBOT_RGBA = (0.15, 0.35, 0.8, 1.0)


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


class Simulator:
    """One robot in one world; advance it with :meth:`tick` (``1 / tick_hz`` of sim time)."""

    def __init__(self, world: World, config: SimConfig | None = None, seed: int = 0,
                 start: Pose2D | None = None, gui: bool = False) -> None:
        self.world = world
        self.config = config or SimConfig()
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        pb.resetSimulation(physicsClientId=self.client)
        pb.setPhysicsEngineParameter(fixedTimeStep=1.0 / self.config.physics_hz,
                                     deterministicOverlappingPairs=1,
                                     physicsClientId=self.client)
        pb.setGravity(0, 0, -9.81, physicsClientId=self.client)
        self.bodies = build_scene(self.client, world)
        self.start = start or world.start.pose
        self.robot = self._build_robot(self.start)
        self.base = OmniBase(self.config.limits)
        self.odometry = Odometry(self.config.odometry, stream(seed, "odometry"))
        self.steps = 0
        self.contacts = 0
        self._touching = False
        self._pose = self.start
        self._targets: tuple[float, float, float] | None = None  # last sent to the motors
        self.odometry_on = True  # off when nobody reads odometry (its own random stream)

    @property
    def t(self) -> float:
        """Sim time in seconds, derived from the step count (never accumulated)."""
        return self.steps / self.config.physics_hz

    @property
    def next_tick_t(self) -> float:
        """Sim time after the next :meth:`tick`."""
        return (self.steps + self.config.substeps) / self.config.physics_hz

    def _build_robot(self, start: Pose2D) -> int:
        rc, c = self.config.robot, self.client
        half = (rc.length_m / 2, rc.width_m / 2, rc.height_m / 2)
        body_pos = (rc.body_offset_x_m, 0.0, rc.ground_clearance_m + rc.height_m / 2)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half,
                                      collisionFramePosition=body_pos, physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=ROBOT_RGBA,
                                   visualFramePosition=body_pos, physicsClientId=c)
        zero, ident = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
        robot = pb.createMultiBody(
            baseMass=0, basePosition=zero,
            linkMasses=[0.1, 0.1, rc.mass_kg], linkCollisionShapeIndices=[-1, -1, col],
            linkVisualShapeIndices=[-1, -1, vis], linkPositions=[zero] * 3,
            linkOrientations=[ident] * 3, linkInertialFramePositions=[zero, zero, body_pos],
            linkInertialFrameOrientations=[ident] * 3, linkParentIndices=[0, 1, 2],
            linkJointTypes=[pb.JOINT_PRISMATIC, pb.JOINT_PRISMATIC, pb.JOINT_REVOLUTE],
            linkJointAxis=[(1, 0, 0), (0, 1, 0), (0, 0, 1)], physicsClientId=c)
        for joint, value in enumerate(start.to_xyt()):
            pb.resetJointState(robot, joint, value, physicsClientId=c)
            pb.changeDynamics(robot, joint, linearDamping=0, angularDamping=0,
                              jointDamping=0, physicsClientId=c)
        return robot

    def command(self, source: str, twist: Twist, stamp_s: float | None = None) -> bool:
        """Feed a command from ``source`` ("teleop" or "auto") now; False if it was stale."""
        return self.base.command(source, twist, self.t, stamp_s)

    def emergency_stop(self, engaged: bool) -> None:
        """Latch or release the base's emergency stop."""
        self.base.emergency_stop(engaged)

    def forget_source(self, source: str) -> None:
        """The publisher of ``source`` is gone (its liveliness token vanished)."""
        self.base.forget(source)

    def _joints(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        jx, jy, jyaw = pb.getJointStates(self.robot, (0, 1, 2), physicsClientId=self.client)
        return (jx[0], jy[0], jyaw[0]), (jx[1], jy[1], jyaw[1])

    def tick(self, quiet: bool = False) -> RobotState | None:
        """Advance one tick of physics substeps and report the new state.

        ``quiet`` is for a tick whose state nobody reads (lock-step trials between
        periods): the same physics, contacts and odometry, but no state is built and
        None is returned, unless a contact began.
        """
        rc, hz, client = self.config.robot, self.config.physics_hz, self.client
        dt, forces = 1.0 / hz, (rc.motor_force_n, rc.motor_force_n, rc.motor_torque_nm)
        yaw = self._pose.yaw
        for _ in range(self.config.substeps):
            sp = self.base.step(self.steps / hz, dt)  # self.t, without the property
            # heading at mid-step, predicted from the setpoint (read back once per tick)
            mid = yaw + 0.5 * sp.wz * dt
            c, s = math.cos(mid), math.sin(mid)
            targets = (c * sp.vx - s * sp.vy, s * sp.vx + c * sp.vy, sp.wz)
            if targets != self._targets:  # the motors keep their targets between steps
                pb.setJointMotorControlArray(
                    self.robot, (0, 1, 2), pb.VELOCITY_CONTROL, targetVelocities=targets,
                    forces=forces, physicsClientId=client)
                self._targets = targets
            pb.stepSimulation(physicsClientId=client)
            self.steps += 1
            yaw += sp.wz * dt
        (x, y, yaw), joint_velocity = self._joints()
        pose = Pose2D(x, y, wrap_angle(yaw))
        odom_pose = self._dead_reckon(pose) if self.odometry_on else self.odometry.pose
        self._pose = pose
        contact_xy = self._contact_began()
        if quiet and contact_xy is None:
            return None
        return RobotState(self.t, pose, self._velocity(yaw, joint_velocity), odom_pose,
                          Twist(*self.odometry.velocity), contact_xy, self.contacts,
                          self.base.active_source(self.t) or "")

    @staticmethod
    def _velocity(yaw: float, world_velocity: tuple[float, float, float]) -> Twist:
        """The joints' world-frame velocity in the robot frame at (unwrapped) ``yaw``."""
        (vxw, vyw, wz), c, s = world_velocity, math.cos(yaw), math.sin(yaw)
        return Twist(c * vxw + s * vyw, -s * vxw + c * vyw, wz)

    def observe(self) -> RobotState:
        """The current state without advancing time (no contact event, odometry as is)."""
        (x, y, yaw), joint_velocity = self._joints()
        return RobotState(self.t, Pose2D(x, y, wrap_angle(yaw)),
                          self._velocity(yaw, joint_velocity), self.odometry.pose,
                          Twist(*self.odometry.velocity), None, self.contacts,
                          self.base.active_source(self.t) or "")

    def _dead_reckon(self, pose: Pose2D) -> Pose2D:
        """Feed the tick's motion (the last pose inverted, composed with ``pose``: the
        arithmetic of Pose2D.inverse and .compose without the objects) to the odometry."""
        last = self._pose
        c, s = math.cos(last.yaw), math.sin(last.yaw)
        ix, iy, iyaw = -c * last.x - s * last.y, s * last.x - c * last.y, wrap_angle(-last.yaw)
        c, s = math.cos(iyaw), math.sin(iyaw)
        return self.odometry.update(ix + c * pose.x - s * pose.y, iy + s * pose.x + c * pose.y,
                                    wrap_angle(iyaw + pose.yaw), 1.0 / self.config.tick_hz)

    def _contact_began(self) -> tuple[float, float] | None:
        points = pb.getContactPoints(bodyA=self.robot, physicsClientId=self.client)
        touching = [p for p in points if self.bodies.get(p[2], "floor") != "floor"]
        began = bool(touching) and not self._touching
        self._touching = bool(touching)
        if not began:
            return None
        self.contacts += 1
        return (float(touching[0][6][0]), float(touching[0][6][1]))

    def close(self) -> None:
        if self.client >= 0:
            pb.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> Simulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
