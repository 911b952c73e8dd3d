"""The simulator's state as wire messages (pure: builds messages, publishes nothing)."""

from __future__ import annotations

from collections.abc import Callable

from services.sim.simulator import RobotState
from shared import keys
from shared import messages as m
from shared.keys import Topic


def state_messages(state: RobotState, speed: float, seq: Callable[[Topic], int]
                   ) -> list[tuple[Topic, m.Message]]:
    """Clock, ground truth, odometry and (when one began) a contact event."""
    t, p, v = state.t, state.pose, state.velocity
    o, ov = state.odom_pose, state.odom_velocity
    out: list[tuple[Topic, m.Message]] = [
        (keys.CLOCK, m.Clock(t=t, seq=seq(keys.CLOCK), speed=speed)),
        (keys.POSE, m.Pose(t=t, seq=seq(keys.POSE), x=p.x, y=p.y, yaw=p.yaw, vx=v.vx,
                           vy=v.vy, wz=v.wz)),
        (keys.ODOM, m.Odometry(t=t, seq=seq(keys.ODOM), x=o.x, y=o.y, yaw=o.yaw, vx=ov.vx,
                               vy=ov.vy, wz=ov.wz)),
    ]
    if state.contact_xy is not None:
        out.append((keys.CONTACT, m.Contact(t=t, seq=seq(keys.CONTACT), x=state.contact_xy[0],
                                            y=state.contact_xy[1], count=state.contacts)))
    return out
