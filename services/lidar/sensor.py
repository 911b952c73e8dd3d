"""The LiDAR as a sensor part: a ray-cast scan from each period's true pose."""

from __future__ import annotations

from services.lidar.model import LidarConfig, LidarModel
from shared import keys
from shared import messages as m
from shared.geometry import Pose2D
from shared.roles.sensor import SensorKind
from shared.world import World


class LidarSensor:
    """Casts :class:`LidarModel` scans; one ``lidar/scan`` message per period."""

    name = "lidar"
    topic = keys.SCAN

    def __init__(self, world: World, config: LidarConfig, seed: int) -> None:
        self.config = config
        self.period_s = 1.0 / config.rate_hz
        self.model = LidarModel(world, config, seed=seed)

    def sense(self, pose: m.Pose) -> m.LidarScan:
        points = self.model.scan(Pose2D(pose.x, pose.y, pose.yaw))
        return m.LidarScan(t=pose.t, n=len(points), points=points, layers=self.config.layers,
                           range_max=self.config.range_max_m, run=pose.run)

    def close(self) -> None:
        self.model.close()


LIDAR = SensorKind("lidar", LidarConfig, LidarSensor)
