"""The PyBullet simulation of the OmniRobot in a world: physics, base, odometry, contacts.

The robot body rides on two prismatic joints and one revolute joint (x, y, yaw)
whose velocity motors track the base setpoint, so it moves exactly as an ideal
omnidirectional base commands while walls and boxes stop it physically.
"""

from __future__ import annotations

import math

from services.core.scene import build_scene, pb
from services.sim.drive import DrivenRobot, SimConfig
from shared.geometry import Pose2D, wrap_angle
from shared.robot import RobotState, Twist
from shared.world import World

__all__ = ["SimConfig", "Simulator"]
ROBOT_RGBA = (0.15, 0.35, 0.8, 1.0)


class Simulator(DrivenRobot):
    """One robot in one world under PyBullet's solver; advance it with :meth:`tick`."""

    def __init__(self, world: World, config: SimConfig | None = None, seed: int = 0,
                 start: Pose2D | None = None, gui: bool = False) -> None:
        super().__init__(world, config, seed, start)
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        pb.resetSimulation(physicsClientId=self.client)
        pb.setPhysicsEngineParameter(fixedTimeStep=1.0 / self.config.physics_hz,
                                     deterministicOverlappingPairs=1,
                                     physicsClientId=self.client)
        pb.setGravity(0, 0, -9.81, physicsClientId=self.client)
        self.bodies = build_scene(self.client, world)
        self.robot = self._build_robot(self.start)
        self._targets: tuple[float, float, float] | None = None  # last sent to the motors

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
        return self._state(pose, self._velocity(yaw, joint_velocity), odom_pose, contact_xy)

    @staticmethod
    def _velocity(yaw: float, world_velocity: tuple[float, float, float]) -> Twist:
        """The joints' world-frame velocity in the robot frame at (unwrapped) ``yaw``."""
        (vxw, vyw, wz), c, s = world_velocity, math.cos(yaw), math.sin(yaw)
        return Twist(c * vxw + s * vyw, -s * vxw + c * vyw, wz)

    def observe(self) -> RobotState:
        """The current state without advancing time (no contact event, odometry as is)."""
        (x, y, yaw), joint_velocity = self._joints()
        return self._state(Pose2D(x, y, wrap_angle(yaw)), self._velocity(yaw, joint_velocity),
                           self.odometry.pose, None)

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
