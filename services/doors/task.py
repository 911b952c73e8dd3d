"""The door task (the original Activity 3): start in room A, go A -> B -> A through the door.

Success: the robot's centre came within ``reach_m`` of room B's centre, crossed back,
and came within ``reach_m`` of room A's centre, inside the time limit, without a
contact. Recorded: each milestone's time, contacts, the body's smallest clearance to
any wall while crossing, the time spent in each state, and why a trial failed.
"""

from __future__ import annotations

import math
from collections import defaultdict

from services.doors.report import DOOR_SUMMARY, render_door_trial
from shared import keys
from shared import messages as m
from shared.config import ConfigError
from shared.geometry import Pose2D
from shared.robot import RobotConfig
from shared.roles.node import Output
from shared.roles.task import Task
from shared.world import World

REACH_M = 0.3
TIME_LIMIT_S = 300.0
MILESTONES = ("reached_B", "back_in_A", "reached_A")


class DoorTrial:
    """Scores one door-crossing trial from the ground truth and the controller's state."""

    inputs = (keys.POSE, keys.CONTACT, keys.CONTROLLER_STATE)

    def __init__(self, world: World, duration_s: float) -> None:
        if len(world.rooms) < 2:
            raise ConfigError(f"{world.name}: the door task needs two [[rooms]]; use a world "
                              "with both rooms, such as two_rooms")
        self.world, self.duration_s = world, duration_s
        self.robot = RobotConfig()
        self.t0 = self.t = None
        self.times: dict[str, float] = {}
        self.contacts: list[tuple[float, float, float]] = []
        self.state, self.state_t0 = "", 0.0
        self.durations: dict[str, float] = defaultdict(float)
        self.crossing_clearance_m = math.inf
        self.path: list[tuple[float, float]] = []

    @property
    def done(self) -> bool:
        over = self.t is not None and self.t - self.t0 >= self.duration_s - 1e-9
        return over or len(self.times) == len(MILESTONES) or bool(self.contacts)

    def _room_of(self, pose: Pose2D) -> int | None:
        for k, room in enumerate(self.world.rooms[:2]):
            dx, dy = pose.x - room.center[0], pose.y - room.center[1]
            c, s = math.cos(room.yaw_rad), math.sin(room.yaw_rad)
            if abs(c * dx + s * dy) <= room.size_m[0] / 2 and \
                    abs(-s * dx + c * dy) <= room.size_m[1] / 2:
                return k
        return None

    def feed(self, topic: keys.Topic, msg: m.Message) -> list[Output]:
        if self.done:
            return []
        if isinstance(msg, m.Contact):
            self.contacts.append((round(msg.t - self.t0, 3), msg.x, msg.y))
        elif isinstance(msg, m.ControllerState):
            name = msg.state.split()[0]
            if name != self.state:
                if self.state:
                    self.durations[self.state] += msg.t - self.state_t0
                self.state, self.state_t0 = name, msg.t
        elif isinstance(msg, m.Pose):
            self._pose(msg)
        return []

    def _pose(self, msg: m.Pose) -> None:
        pose = Pose2D(msg.x, msg.y, msg.yaw)
        self.t0 = msg.t if self.t0 is None else self.t0
        self.t = msg.t
        if len(self.path) == 0 or math.dist(self.path[-1], (pose.x, pose.y)) > 0.05:
            self.path.append((pose.x, pose.y))
        if self.state == "CROSS_DOOR":
            clearance = float(self.world.clearance(self.robot.footprint(pose)).min())
            self.crossing_clearance_m = min(self.crossing_clearance_m, clearance)
        a, b = self.world.rooms[0].center, self.world.rooms[1].center
        elapsed = round(msg.t - self.t0, 3)
        if "reached_B" not in self.times and math.dist(b, (pose.x, pose.y)) < REACH_M:
            self.times["reached_B"] = elapsed
        elif "reached_B" in self.times and "back_in_A" not in self.times \
                and self._room_of(pose) == 0:
            self.times["back_in_A"] = elapsed
        elif "back_in_A" in self.times and math.dist(a, (pose.x, pose.y)) < REACH_M:
            self.times["reached_A"] = elapsed

    def progress(self) -> dict:
        """The running figures (for a learning environment's reward and info)."""
        return {"milestones": len(self.times), "contacts": len(self.contacts),
                "success": len(self.times) == len(MILESTONES) and not self.contacts,
                "elapsed_s": (self.t or 0.0) - (self.t0 or 0.0)}

    def result(self) -> dict:
        success = len(self.times) == len(MILESTONES) and not self.contacts
        if success:
            reason = ""
        elif self.contacts:
            t, x, y = self.contacts[0]
            reason = f"contact at ({x:.2f}, {y:.2f}) after {t:.1f} s in {self.state}"
        else:
            reason = f"time limit in {self.state}"
        durations = dict(self.durations)
        if self.state and self.t is not None:
            durations[self.state] = durations.get(self.state, 0.0) + self.t - self.state_t0
        clearance = self.crossing_clearance_m
        return {"success": success, "failure": reason, "milestones_s": dict(self.times),
                "contacts": len(self.contacts), "first_contact": list(self.contacts[:1]),
                "crossing_clearance_m": None if math.isinf(clearance) else round(clearance, 4),
                "state_s": {k: round(v, 3) for k, v in sorted(durations.items())},
                "sim_duration_s": round((self.t or 0.0) - (self.t0 or 0.0), 6)}

    def artefacts(self, title: str) -> dict[str, bytes]:
        return {".png": render_door_trial(self.world, self.path, title)}


DOORS = Task(name="doors", sensors=("lidar", "camera"), controller="doors",
             evaluator=DoorTrial, service="crossing", summary=DOOR_SUMMARY,
             duration_s=TIME_LIMIT_S, score=("success", True),
             description="room A -> B -> A through the door, guided by coloured patches")
