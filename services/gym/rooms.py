"""The rooms of a vector environment: kinematic trials stepped together without the bus.

Room i has the world, start, LiDAR, odometry and evaluator an
:class:`~services.trials.episode.Episode` of the same spec on the kinematic engine has,
and is fed the same messages in the same order, so its episode is a single
environment's of the same seed, number for number. The robots move as one
:class:`~services.sim.fleet.Fleet`; each room's LiDAR scan (its rays already cast as one
array) and its evaluator still run one room at a time.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from services.core.registry import SENSORS, TASKS
from services.sim.drive import SimConfig
from services.sim.fleet import Fleet
from services.trials.engine import engine
from services.trials.spec import TrialSpec
from shared import keys
from shared import messages as m
from shared.geometry import Pose2D
from shared.lidar_filters import preprocess
from shared.schedule import CONTROL_PERIOD_S, PeriodSchedule
from shared.seeding import stream
from shared.world_loader import load_world

ENGINE = "kinematic"  # rooms step in the kinematic engine: no solver to batch


class Room:
    """What room i keeps besides its robot: its trial's world, evaluator and LiDAR."""

    def __init__(self, spec: TrialSpec) -> None:
        self.spec = spec = replace(spec, engine=ENGINE, index=None)
        self.world = load_world(spec.world)
        self.start = self.world.sample_start(stream(spec.seed, "start"))
        self.evaluator = TASKS.get(spec.task).evaluator(self.world, spec.duration_s)
        kind = SENSORS.get("lidar")
        self.lidar = kind.make(self.world, spec.seed, engine(ENGINE).sensor_config(kind.config))
        self.scans = PeriodSchedule(self.lidar.period_s)
        self.observations = PeriodSchedule(CONTROL_PERIOD_S)
        self.wants_pose = getattr(self.evaluator, "wants_at", lambda topic, t: True)
        self.last_t = spec.duration_s + CONTROL_PERIOD_S  # as a lock-step trial ends
        self.points = np.zeros((0, 3))  # the latest scan, filtered as observations are

    def close(self) -> None:
        self.lidar.close()


class Rooms:
    """``n`` rooms (see the module doc); room i starts with :meth:`reset`."""

    def __init__(self, n: int) -> None:
        self.fleet = Fleet(n, SimConfig(physics_hz=engine(ENGINE).physics_hz))
        self.rooms: list[Room | None] = [None] * n

    def reset(self, idx: list[int], specs: list[TrialSpec]) -> None:
        """Rooms ``idx`` afresh, each at the start of its spec's trial (its first scan in).
        Every room is made before any is replaced: if one fails, the others are as they were."""
        made: list[Room] = []
        try:
            for spec in specs:
                made.append(Room(spec))
        except BaseException:
            for room in made:
                room.close()
            raise
        for i, room in zip(idx, made, strict=True):
            if self.rooms[i] is not None:
                self.rooms[i].close()
            self.rooms[i] = room
            self.fleet.place(i, room.world, room.spec.seed, room.start)
        self._publish(np.array(idx, dtype=np.intp), [None] * len(idx))
        self._scan(idx)

    def command(self, i: int, vx: float, vy: float, wz: float) -> None:
        """Room i's command for the current period (it acts from the next tick on)."""
        self.fleet.command(i, vx, vy, wz)

    def advance(self, idx: list[int]) -> np.ndarray:
        """Tick rooms ``idx`` to their next observation; whether each is still running
        (False: its trial ended, as a single environment's step says)."""
        running = np.zeros(self.fleet.n, dtype=bool)
        pending = list(idx)
        while pending:
            pending = [i for i in pending if not self._over(i)]
            if not pending:
                break
            ticking = np.array(pending, dtype=np.intp)
            self._publish(ticking, self.fleet.tick(ticking))
            due = self._scan(pending)
            running[due] = True
            pending = [i for i in pending if i not in due]
        return running

    def _over(self, i: int) -> bool:
        room = self.rooms[i]
        return room.evaluator.done or self.fleet.t(i) >= room.last_t

    def _publish(self, idx: np.ndarray, contacts: list) -> None:
        """Each room's tick to its evaluator, as a dispatcher would deliver it: the pose
        (when the evaluator would take it), then a contact that began."""
        fleet = self.fleet
        for j, i in enumerate(idx.tolist()):
            room, t = self.rooms[i], fleet.t(i)
            x, y, yaw = fleet.pose[i].tolist()
            if room.wants_pose(keys.POSE, t):
                vx, vy, wz = fleet.velocity[i].tolist()
                driven = "auto" if fleet.fresh(i, t) else ""
                room.evaluator.feed(keys.POSE, m.Pose(t=t, x=x, y=y, yaw=yaw, vx=vx, vy=vy,
                                                      wz=wz, run="", driven_by=driven))
            if contacts[j] is not None:
                cx, cy = contacts[j]
                room.evaluator.feed(keys.CONTACT, m.Contact(
                    t=t, x=cx, y=cy, count=int(fleet.contacts.count[i]), run=""))

    def _scan(self, idx: list[int]) -> list[int]:
        """Scan in the rooms of ``idx`` whose LiDAR is due; the rooms whose observation
        that makes due."""
        fleet = self.fleet
        scanning = [i for i in idx if self.rooms[i].scans.due(fleet.t(i))]
        if not scanning:
            return []
        due = []
        for i in scanning:
            room = self.rooms[i]
            points = room.lidar.model.scan(Pose2D(*fleet.pose[i].tolist()))
            room.points = preprocess(np.asarray(points, float))
            if room.observations.due(fleet.t(i)):
                due.append(i)
        return due

    def close(self) -> None:
        for room in self.rooms:
            if room is not None:
                room.close()
        self.rooms = [None] * self.fleet.n
