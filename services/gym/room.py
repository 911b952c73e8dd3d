"""One room of a vector environment: a kinematic trial stepped without the bus.

The same world, start, simulator, LiDAR and evaluator as an
:class:`~services.trials.episode.Episode` on the kinematic engine, fed the same
messages in the same order, but called directly instead of through a dispatcher: a
room's episode is the episode a single environment of the same seed has, number for
number. Its scan is cast by the caller (:meth:`pose_to_scan`, :meth:`take_scan`), so
that many rooms can cast theirs in one batch.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from services.core.registry import SENSORS, TASKS
from services.lidar.model import LidarConfig, LidarModel
from services.sim.wire import state_messages
from services.trials.engine import engine
from services.trials.spec import TrialSpec
from shared import keys
from shared.geometry import Pose2D
from shared.lidar_filters import preprocess
from shared.robot import RobotState, Twist
from shared.schedule import CONTROL_PERIOD_S, PeriodSchedule
from shared.seeding import stream
from shared.world_loader import load_world

ENGINE = "kinematic"  # rooms step in the kinematic engine: no solver to batch


def lidar_config() -> LidarConfig:
    """The LiDAR's settings on the kinematic engine (as a trial on it has them)."""
    return engine(ENGINE).sensor_config(SENSORS.get("lidar").config)


class Room:
    """One trial of ``spec`` (which names the kinematic engine) without the bus."""

    def __init__(self, spec: TrialSpec) -> None:
        self.spec = spec = replace(spec, engine=ENGINE, index=None)
        self.world = load_world(spec.world)
        self.start = self.world.sample_start(stream(spec.seed, "start"))
        self.evaluator = TASKS.get(spec.task).evaluator(self.world, spec.duration_s)
        self.sim = engine(ENGINE).simulator(self.world, spec.seed, self.start)
        self.sim.odometry_on = True
        self.lidar = LidarModel(self.world, lidar_config(), spec.seed)
        self._scan_schedule = PeriodSchedule(1.0 / self.lidar.config.rate_hz)
        self._observe_schedule = PeriodSchedule(CONTROL_PERIOD_S)
        self._evaluated = self.evaluator.inputs
        self._last_t = spec.duration_s + CONTROL_PERIOD_S  # as a lock-step trial ends
        self.velocity = np.zeros(3, np.float32)  # the latest odometry's twist
        self.points = np.zeros((0, 3))           # the latest scan, filtered
        self.scan_pose: Pose2D | None = None     # a scan is due from this pose
        self.t = 0.0
        self._publish(self.sim.observe())

    def command(self, vx: float, vy: float, wz: float) -> None:
        """The command for the current period (it acts from the next tick on)."""
        self.sim.command("auto", Twist(vx, vy, wz), self.t)

    def advance(self) -> bool:
        """Tick until a scan is due (True: cast it from ``scan_pose`` and hand it to
        :meth:`take_scan`) or the trial has ended (False)."""
        while not (self.evaluator.done or self.sim.t >= self._last_t):
            self._publish(self.sim.tick())
            if self.scan_pose is not None:
                return True
        return False

    def take_scan(self, points: np.ndarray) -> bool:
        """The scan cast from ``scan_pose`` (float32 robot-frame hits, as on the wire);
        True if it makes an observation due (as every scan does at the LiDAR's default
        rate, one a control period)."""
        self.points = preprocess(np.asarray(points, float))
        self.scan_pose = None
        return self._observe_schedule.due(self.t)

    def _publish(self, state: RobotState) -> None:
        """The tick's state to the evaluator and the LiDAR, in a dispatcher's order."""
        self.t = state.t
        for topic, msg in state_messages(state, 0.0, lambda tp: tp in self._evaluated
                                         or tp == keys.ODOM):
            if topic == keys.ODOM:
                self.velocity = np.array([msg.vx, msg.vy, msg.wz], np.float32)
                continue
            if topic == keys.POSE and self._scan_schedule.due(msg.t):
                self.scan_pose = Pose2D(msg.x, msg.y, msg.yaw)
            self.evaluator.feed(topic, msg)

    def progress(self) -> dict:
        return self.evaluator.progress()

    def close(self) -> None:
        self.lidar.close()
        self.sim.close()
