"""The simulator on the wire: its state as messages, and its command inputs as a node.

Pure glue with no Zenoh: the sim service and the lock-step harness both use it, so
the simulator publishes and obeys the same messages in both.
"""

from __future__ import annotations

from collections.abc import Callable

from services.sim.drive import DrivenRobot
from shared import keys
from shared import messages as m
from shared.keys import Topic
from shared.robot import RobotState, Twist
from shared.roles.node import Output

SOURCE_OF_TOPIC = {keys.CMD_TELEOP: "teleop", keys.CMD_AUTO: "auto"}
STATE_TOPICS = (keys.CLOCK, keys.ODOM, keys.POSE)  # what state_messages sends every tick


def state_messages(state: RobotState, speed: float,
                   wanted: Callable[[Topic], bool] = lambda _: True, run: str = "",
                   world: str = "") -> list[Output]:
    """Clock, odometry, ground truth and (when one began) a contact event; only ``wanted``.

    ``run`` is the live sim's identity (empty in lock-step trials, which are runs by
    construction): consumers that keep state over time reset when it changes. ``world``
    names the live sim's world on ``sim/clock``, so any client can tell which it is.
    """
    t, p, v = state.t, state.pose, state.velocity
    out: list[Output] = []
    if wanted(keys.CLOCK):
        out.append((keys.CLOCK, m.Clock(t=t, speed=speed, run=run, world=world)))
    if wanted(keys.ODOM):  # before the pose, so odometry at t is in before the scan at t
        o, ov = state.odom_pose, state.odom_velocity
        out.append((keys.ODOM, m.Odometry(t=t, x=o.x, y=o.y, yaw=o.yaw, vx=ov.vx, vy=ov.vy,
                                          wz=ov.wz, run=run)))
    if wanted(keys.POSE):
        out.append((keys.POSE, m.Pose(t=t, x=p.x, y=p.y, yaw=p.yaw, vx=v.vx, vy=v.vy,
                                      wz=v.wz, run=run, driven_by=state.driven_by)))
    if state.contact_xy is not None and wanted(keys.CONTACT):
        out.append((keys.CONTACT, m.Contact(t=t, x=state.contact_xy[0], y=state.contact_xy[1],
                                            count=state.contacts, run=run)))
    return out


class CommandIntake:
    """``cmd/estop``, ``cmd/teleop`` and ``cmd/auto`` into the base; counts stale ones."""

    name = "sim"
    inputs = (keys.CMD_ESTOP, keys.CMD_TELEOP, keys.CMD_AUTO)
    latest_only = False  # in order: garbage or a newer command must not hide a good one
    done = False

    def __init__(self, sim: DrivenRobot) -> None:
        self.sim = sim
        self.stale = 0

    def receive(self, topic: Topic, msg: m.Message) -> list[Output]:
        if isinstance(msg, m.EmergencyStop):
            self.sim.emergency_stop(bool(msg.engaged))
            return []
        assert isinstance(msg, m.VelocityCommand)
        if not self.sim.command(SOURCE_OF_TOPIC[topic], Twist(msg.vx, msg.vy, msg.wz), msg.t):
            self.stale += 1
        return []

    def close(self) -> None:
        """The simulator belongs to whoever built it."""
