"""Many robots on the kinematic engine stepped at once, as arrays.

Robot i of a :class:`Fleet` moves as a :class:`~services.sim.kinematic.KinematicSimulator`
of the same world, seed and start does, number for number: the base's ramps toward its
command (:class:`~services.sim.omni_base.OmniBase`), the motion at mid-step heading, and
the odometry's scale errors and noise drawn from the robot's own stream
(:class:`~services.sim.odometry.Odometry`), each the same arithmetic in numpy across the
robots. The ticks' moves are checked against each robot's own world together
(:class:`~services.sim.contacts.Contacts`, which the single simulator runs for its one
room), which costs nothing while no obstacle is within reach. Commands come from one
source, ``auto``, stamped when given. Equal numbers need numpy's float64 ``cos`` and
``sin`` to be libm's, as ``math``'s are (they are with numpy 2.4 here; the tests compare
bit for bit, so a numpy that changes this fails them).
"""

from __future__ import annotations

import math

import numpy as np

from services.sim.contacts import Contacts, hypot
from services.sim.drive import SimConfig
from services.sim.odometry import NORMALS_BLOCK
from services.sim.omni_base import OmniBase
from shared.geometry import Pose2D, wrap_angles
from shared.robot import Twist
from shared.seeding import stream
from shared.world import World


class Fleet:
    """``n`` robots, each placed in a world of its own (:meth:`place`), ticked together."""

    def __init__(self, n: int, config: SimConfig | None = None) -> None:
        self.config = config = config or SimConfig()
        self.n = n
        self.base = OmniBase(config.limits)   # its clamp: each command's limits
        self.pose = np.zeros((n, 3))          # x, y, yaw (wrapped), world frame
        self.yaw = np.zeros(n)                # unwrapped, as a revolute joint's angle
        self.setpoint = np.zeros((n, 3))      # the base's ramped velocity, robot frame
        self.target = np.zeros((n, 3))        # the last command, clamped
        self.received_t = np.full(n, -math.inf)
        self.velocity = np.zeros((n, 3))      # what the body did over the last tick
        self.odom = np.zeros((n, 3))          # the odometry's pose and twist
        self.odom_velocity = np.zeros((n, 3))
        self.scale = np.ones((n, 3))          # the odometry's per-trial scale errors
        self.normals = np.zeros((n, 3 * NORMALS_BLOCK))
        self.used = np.full(n, NORMALS_BLOCK)  # odometry steps taken from the block
        self.steps = np.zeros(n, dtype=np.int64)
        self.rngs: list[np.random.Generator | None] = [None] * n
        self.contacts = Contacts(n, config.robot)

    def place(self, i: int, world: World, seed: int, start: Pose2D) -> None:
        """Robot i afresh at ``start`` in ``world``, its odometry drawn from ``seed``."""
        rng = stream(seed, "odometry")
        self.scale[i] = 1.0 + self.config.odometry.scale_sigma * rng.standard_normal(3)
        self.rngs[i], self.used[i] = rng, NORMALS_BLOCK
        self.pose[i] = (start.x, start.y, start.yaw)
        self.yaw[i] = start.yaw
        for array in (self.setpoint, self.target, self.velocity, self.odom,
                      self.odom_velocity):
            array[i] = 0.0
        self.received_t[i], self.steps[i] = -math.inf, 0
        self.contacts.place(i, world)

    def t(self, i: int) -> float:
        """Robot i's sim time, from its step count (never accumulated)."""
        return int(self.steps[i]) / self.config.physics_hz

    def command(self, i: int, vx: float, vy: float, wz: float) -> None:
        """Robot i's command, received now (the base clamps it)."""
        twist = self.base.clamp(Twist(vx, vy, wz))
        self.target[i] = (twist.vx, twist.vy, twist.wz)
        self.received_t[i] = self.t(i)

    def fresh(self, idx: np.ndarray | int, now: np.ndarray | float) -> np.ndarray:
        """Whether each robot's last command is still within the base's timeout at ``now``."""
        return now - self.received_t[idx] < self.config.limits.auto_timeout_s

    def tick(self, idx: np.ndarray) -> list[tuple[float, float] | None]:
        """One tick of robots ``idx``; where a contact began for each, or None."""
        cfg, lim = self.config, self.config.limits
        hz, dt = cfg.physics_hz, 1.0 / cfg.physics_hz
        x0, y0, yaw0 = self.pose[idx, 0], self.pose[idx, 1], self.yaw[idx]
        x, y, yaw = x0.copy(), y0.copy(), yaw0.copy()
        sp = self.setpoint[idx]
        for k in range(cfg.substeps):
            fresh = self.fresh(idx, (self.steps[idx] + k) / hz)
            goal = np.where(fresh[:, None], self.target[idx], 0.0)
            lin = np.where(fresh, lim.accel_linear_mps2, lim.brake_linear_mps2) * dt
            ang = np.where(fresh, lim.accel_angular_radps2, lim.brake_angular_radps2) * dt
            d = goal - sp
            norm = hypot(d[:, 0], d[:, 1])
            with np.errstate(divide="ignore", invalid="ignore"):
                gain = np.where(norm > 0, np.minimum(1.0, lin / norm), 0.0)
            # at the target already, this leaves the setpoint as the base's shortcut does
            sp = np.stack([sp[:, 0] + gain * d[:, 0], sp[:, 1] + gain * d[:, 1],
                           sp[:, 2] + np.maximum(-ang, np.minimum(ang, d[:, 2]))], 1)
            mid = yaw + 0.5 * sp[:, 2] * dt
            c, s = np.cos(mid), np.sin(mid)
            x += (c * sp[:, 0] - s * sp[:, 1]) * dt
            y += (s * sp[:, 0] + c * sp[:, 1]) * dt
            yaw += sp[:, 2] * dt
        self.steps[idx] += cfg.substeps
        self.setpoint[idx] = sp
        start = np.stack([x0, y0, yaw0], 1)
        moved, cut, began = self.contacts.resolve(idx, start, np.stack([x, y, yaw], 1))
        x, y, yaw = moved[:, 0], moved[:, 1], moved[:, 2]
        velocity = sp.copy()
        tick_s = cfg.substeps * dt
        for j in np.flatnonzero(cut).tolist():  # what the body really did, in its own frame
            vxw, vyw = (x[j] - x0[j]) / tick_s, (y[j] - y0[j]) / tick_s
            c, s = math.cos(yaw[j]), math.sin(yaw[j])
            velocity[j] = (c * vxw + s * vyw, -s * vxw + c * vyw, (yaw[j] - yaw0[j]) / tick_s)
        self.velocity[idx] = velocity
        pose = np.stack([x, y, wrap_angles(yaw)], 1)
        self._dead_reckon(idx, pose)
        self.pose[idx], self.yaw[idx] = pose, yaw
        return began

    def _dead_reckon(self, idx: np.ndarray, pose: np.ndarray) -> None:
        """The tick's robot-frame motion into each robot's odometry (Odometry.update)."""
        last = self.pose[idx]
        c, s = np.cos(last[:, 2]), np.sin(last[:, 2])
        ix, iy = -c * last[:, 0] - s * last[:, 1], s * last[:, 0] - c * last[:, 1]
        iyaw = wrap_angles(-last[:, 2])
        c, s = np.cos(iyaw), np.sin(iyaw)
        dx = ix + c * pose[:, 0] - s * pose[:, 1]
        dy = iy + s * pose[:, 0] + c * pose[:, 1]
        dyaw = wrap_angles(iyaw + pose[:, 2])
        n, dt = self.config.odometry, 1.0 / self.config.tick_hz
        dist = hypot(dx, dy)
        e = self._draw3(idx)
        lin_sigma = n.linear_noise_m_per_sqrt_m * np.sqrt(dist)
        ang_sigma = hypot(n.angular_noise_rad_per_sqrt_m * np.sqrt(dist),
                          n.angular_noise_rad_per_sqrt_rad * np.sqrt(np.abs(dyaw)))
        scale = self.scale[idx]
        mx = dx * scale[:, 0] + lin_sigma * e[:, 0]
        my = dy * scale[:, 1] + lin_sigma * e[:, 1]
        myaw = dyaw * scale[:, 2] + ang_sigma * e[:, 2]
        c, s = np.cos(myaw / 2.0), np.sin(myaw / 2.0)  # at the step's mid-heading
        lx, ly, lyaw = c * mx - s * my, s * mx + c * my, wrap_angles(myaw)
        odom = self.odom[idx]
        c, s = np.cos(odom[:, 2]), np.sin(odom[:, 2])
        self.odom[idx] = np.stack([odom[:, 0] + c * lx - s * ly, odom[:, 1] + s * lx + c * ly,
                                   wrap_angles(odom[:, 2] + lyaw)], 1)
        self.odom_velocity[idx] = np.stack([mx / dt, my / dt, myaw / dt], 1)

    def _draw3(self, idx: np.ndarray) -> np.ndarray:
        """Each robot's next three normals, from its own stream in Odometry's blocks."""
        for i in idx[self.used[idx] >= NORMALS_BLOCK].tolist():
            self.normals[i] = self.rngs[i].standard_normal(3 * NORMALS_BLOCK)
            self.used[i] = 0
        at = 3 * self.used[idx]
        self.used[idx] += 1
        return np.stack([self.normals[idx, at + k] for k in range(3)], 1)
