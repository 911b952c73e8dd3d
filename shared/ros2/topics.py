"""What the ROS 2 bridge publishes and takes, and how zencomp's messages become ROS 2's.

A pure core: :class:`Translator` turns one zencomp message into the ROS 2 messages it
makes (``/odom`` and ``/tf`` from odometry, ``/scan`` and ``/points`` from one scan, ...);
:func:`static_messages` makes the transient-local ones (``/tf_static``, ``/map``) from
the world and the sensors' mounts. The shell (:mod:`services.ros2.bridge`) puts them on
rmw_zenoh's keys.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from shared import keys
from shared import messages as m
from shared.config import check_numbers, doc
from shared.floor_grid import FloorGrid, obstacle_mask
from shared.keys import Topic
from shared.ros2 import convert as c
from shared.ros2.names import DEFAULT_QOS, LATCHED_QOS, SENSOR_QOS, Qos
from shared.world import World


@dataclass(frozen=True)
class RosTopic:
    name: str          # relative to the bridge's namespace
    ros_type: str
    qos: Qos


ODOM = RosTopic("odom", "nav_msgs/msg/Odometry", DEFAULT_QOS)
TF = RosTopic("tf", "tf2_msgs/msg/TFMessage", Qos(depth=100))
TF_STATIC = RosTopic("tf_static", "tf2_msgs/msg/TFMessage", LATCHED_QOS)
SCAN = RosTopic("scan", "sensor_msgs/msg/LaserScan", SENSOR_QOS)
POINTS = RosTopic("points", "sensor_msgs/msg/PointCloud2", SENSOR_QOS)
TRUTH = RosTopic("ground_truth/pose", "geometry_msgs/msg/PoseStamped", DEFAULT_QOS)
ESTIMATE = RosTopic("localiser/pose", "geometry_msgs/msg/PoseWithCovarianceStamped",
                    DEFAULT_QOS)
IMAGE = RosTopic("camera/image/compressed", "sensor_msgs/msg/CompressedImage", SENSOR_QOS)
MAP = RosTopic("map", "nav_msgs/msg/OccupancyGrid", LATCHED_QOS)
CLOCK = RosTopic("clock", "rosgraph_msgs/msg/Clock", Qos(depth=1))
PUBLISHED = (ODOM, TF, TF_STATIC, SCAN, POINTS, TRUTH, ESTIMATE, IMAGE, MAP, CLOCK)
# /cmd_vel as Twist, and as TwistStamped (what newer Nav2 sends)
CMD_VEL = (RosTopic("cmd_vel", "geometry_msgs/msg/Twist", DEFAULT_QOS),
           RosTopic("cmd_vel", "geometry_msgs/msg/TwistStamped", DEFAULT_QOS))
SOURCES: tuple[Topic, ...] = (keys.CLOCK, keys.POSE, keys.ODOM, keys.SCAN, keys.CAMERA_IMAGE,
                              keys.LOCALISER_POSE)


@dataclass(frozen=True)
class BridgeConfig:
    """How zencomp's messages are cut into ROS 2's."""

    map_resolution_m: float = doc(0.05, "cell size of /map")
    estimate_sigma_m: float = doc(0.05, "position spread given with a valid /localiser/pose")
    estimate_sigma_rad: float = doc(0.05, "heading spread given with a valid /localiser/pose")
    lost_sigma_m: float = doc(10.0, "position spread given while the localiser is not valid")
    map_tf_ahead_s: float = doc(0.1, "map -> odom is stamped this far past its estimate's "
                                "time, as AMCL's transform_tolerance, so that lookups in "
                                "map at the newest odometry succeed until the next estimate")

    def __post_init__(self) -> None:
        check_numbers(self)


@dataclass(frozen=True)
class Mounts:
    """Where the sensors sit on ``base_link``, and the LiDAR's layers."""

    lidar_x_m: float
    lidar_z_m: float
    lidar_elevations_rad: tuple[float, ...]   # the layers', lowest first
    lidar_samples: int                        # rays per layer over the full turn
    lidar_range_min_m: float
    lidar_range_max_m: float
    lidar_period_s: float
    camera_x_m: float
    camera_z_m: float

    def scan_shape(self) -> c.ScanShape:
        """The layer nearest the horizontal (its points lie within half a layer's spacing
        of its elevation), one reading per ray; layer k's rays start k / layers of a
        ray's spacing after -pi, as the LiDAR model staggers them."""
        e = np.asarray(self.lidar_elevations_rad)
        k = int(np.argmin(np.abs(e)))
        gap = float(np.min(np.diff(e))) if len(e) > 1 else 0.0
        step = 2 * math.pi / self.lidar_samples
        return c.ScanShape(self.lidar_z_m, float(e[k]), gap / 2 if gap > 0 else 0.02,
                           self.lidar_samples, self.lidar_range_min_m, self.lidar_range_max_m,
                           -math.pi + k / len(e) * step, self.lidar_x_m)


def mounts_from(lidar, camera) -> Mounts:
    """The mounts of a LiDAR and a camera config (``services.lidar``'s and
    ``services.camera``'s, as the registry gives them)."""
    elevations = tuple(float(e) for e in np.linspace(lidar.elevation_min_rad,
                                                     lidar.elevation_max_rad, lidar.layers))
    return Mounts(lidar.mount_x_m, lidar.mount_z_m, elevations, lidar.horizontal_samples,
                  lidar.range_min_m, lidar.range_max_m, 1.0 / lidar.rate_hz, camera.mount_x_m,
                  camera.mount_z_m)


Out = tuple[RosTopic, object]


ODOM_KEPT = 600  # odometry messages kept to pair an estimate with its own time (10 s at 60 Hz)


class Translator:
    """zencomp messages in, ROS 2 messages out (keeps recent odometry for map -> odom)."""

    def __init__(self, config: BridgeConfig, mounts: Mounts) -> None:
        self.config, self.mounts = config, mounts
        self.shape = mounts.scan_shape()
        self.odoms: deque[m.Odometry] = deque(maxlen=ODOM_KEPT)

    def odom_at(self, t: float) -> m.Odometry | None:
        """The newest odometry at or before sim time ``t`` (what the estimate saw)."""
        times = [o.t for o in self.odoms]
        i = bisect.bisect_right(times, t + 1e-9)
        return self.odoms[i - 1] if i else None

    def take(self, topic: Topic, msg: m.Message) -> list[Out]:
        if topic is keys.ODOM:
            if self.odoms and msg.t < self.odoms[-1].t:  # a new sim run: time starts again
                self.odoms.clear()
            self.odoms.append(msg)
            tf = c.transform(msg.t, c.ODOM, c.BASE, msg.x, msg.y, msg.yaw)
            return [(ODOM, c.odometry(msg)), (TF, c.tf_message([tf]))]
        if topic is keys.POSE:
            return [(TRUTH, c.ground_truth(msg))]
        if topic is keys.SCAN:
            return [(SCAN, c.laser_scan(msg, self.shape, self.mounts.lidar_period_s)),
                    (POINTS, c.point_cloud(msg))]
        if topic is keys.CLOCK:
            return [(CLOCK, c.clock(msg.t))]
        if topic is keys.CAMERA_IMAGE:
            return [(IMAGE, c.compressed_image(msg.t, jpeg_of(msg)))]
        if topic is keys.LOCALISER_POSE:
            return self._estimate(msg)
        return []

    def _estimate(self, est: m.LocaliserPose) -> list[Out]:
        cfg = self.config
        sigma_m, sigma_rad = (cfg.estimate_sigma_m, cfg.estimate_sigma_rad) if est.valid \
            else (cfg.lost_sigma_m, math.pi)
        out: list[Out] = [(ESTIMATE, c.estimate(est, sigma_m, sigma_rad))]
        odom = self.odom_at(est.t)
        if est.valid and odom is not None:
            x, y, yaw = c.map_to_odom(est, odom)
            out.append((TF, c.tf_message([c.transform(est.t + cfg.map_tf_ahead_s, c.MAP,
                                                      c.ODOM, x, y, yaw)])))
        return out


def jpeg_of(img: m.CameraImage) -> bytes:
    """The panorama as JPEG (it usually is one already)."""
    if img.encoding == "jpeg":
        return img.data
    pixels = np.frombuffer(img.data, np.uint8).reshape(img.height, img.width, 3)
    ok, data = cv2.imencode(".jpg", pixels)
    if not ok:
        raise ValueError("the camera image does not encode as JPEG")
    return data.tobytes()


def occupied_cells(world: World, resolution_m: float) -> tuple[np.ndarray, tuple[float, float]]:
    """Every wall and box on the coverage evaluator's own raster of the world
    (:class:`~shared.floor_grid.FloorGrid`); the grid's lower-left corner."""
    grid = FloorGrid.around(world, resolution_m)
    return obstacle_mask(world, grid).astype(bool), (grid.x0_m, grid.y0_m)


def static_messages(world: World | None, config: BridgeConfig, mounts: Mounts) -> list[Out]:
    """``/tf_static`` (base_link -> laser, camera) and, given a world, ``/map``; at t = 0."""
    tfs = [c.transform(0.0, c.BASE, c.LASER, mounts.lidar_x_m, 0.0, 0.0, mounts.lidar_z_m),
           c.transform(0.0, c.BASE, c.CAMERA, mounts.camera_x_m, 0.0, 0.0, mounts.camera_z_m)]
    out: list[Out] = [(TF_STATIC, c.tf_message(tfs))]
    if world is not None:
        grid, origin = occupied_cells(world, config.map_resolution_m)
        out.append((MAP, c.occupancy_grid(grid, config.map_resolution_m, origin)))
    return out
