"""zencomp's messages as ROS 2 messages (REP-103 axes, REP-105 frames), pure functions.

Frames: ``map`` (the world), ``odom`` (where odometry started), ``base_link`` (the robot,
on the floor), ``laser`` and ``camera`` (fixed on it). Stamps are sim time, so ROS 2 nodes
run with ``use_sim_time`` on ``/clock``. Messages are ``rosbags`` objects; :func:`to_cdr`
serialises one with its 4-byte encapsulation header.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache

import numpy as np
from rosbags.typesys import Stores, get_typestore

from shared import messages as m

MAP, ODOM, BASE, LASER, CAMERA = "map", "odom", "base_link", "laser", "camera"
STORE = Stores.ROS2_JAZZY


@cache
def store():
    """The message definitions of ROS 2 Jazzy (the distribution rmw_zenoh's layout is from)."""
    return get_typestore(STORE)


def type_hash(ros_type: str) -> str:
    """The type's RIHS01 hash, as ROS 2 computes it from the definition.

    Also builds the type's CDR code now (rosbags generates it on first use, up to tens of
    milliseconds), so that the first message of each type is not the slow one."""
    store().get_msgdef(ros_type)
    return store().hash_rihs01(ros_type)


def to_cdr(msg, ros_type: str) -> bytes:
    return bytes(store().serialize_cdr(msg, ros_type, little_endian=True))


def from_cdr(data: bytes, ros_type: str):
    """Decode; a payload that is not this type's CDR raises (see :func:`decode_errors`)."""
    return store().deserialize_cdr(data, ros_type)


def _t(name: str):
    return store().types[name]


def stamp(t_s: float):
    ns = round(t_s * 1e9)
    return _t("builtin_interfaces/msg/Time")(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(t_s: float, frame: str):
    return _t("std_msgs/msg/Header")(stamp=stamp(t_s), frame_id=frame)


def quaternion(yaw: float):
    return _t("geometry_msgs/msg/Quaternion")(x=0.0, y=0.0, z=math.sin(yaw / 2),
                                              w=math.cos(yaw / 2))


def vector(x: float = 0.0, y: float = 0.0, z: float = 0.0, kind: str = "Vector3"):
    return _t(f"geometry_msgs/msg/{kind}")(x=float(x), y=float(y), z=float(z))


def pose(x: float, y: float, yaw: float, z: float = 0.0):
    return _t("geometry_msgs/msg/Pose")(position=vector(x, y, z, "Point"),
                                        orientation=quaternion(yaw))


def transform(t_s: float, parent: str, child: str, x: float, y: float, yaw: float,
              z: float = 0.0):
    tf = _t("geometry_msgs/msg/Transform")(translation=vector(x, y, z),
                                           rotation=quaternion(yaw))
    return _t("geometry_msgs/msg/TransformStamped")(header=header(t_s, parent),
                                                    child_frame_id=child, transform=tf)


def tf_message(transforms: list):
    return _t("tf2_msgs/msg/TFMessage")(transforms=transforms)


def odometry(odom: m.Odometry):
    """``/odom``: odometry's pose in ``odom``, its velocity in ``base_link``."""
    twist = _t("geometry_msgs/msg/Twist")(linear=vector(odom.vx, odom.vy),
                                          angular=vector(z=odom.wz))
    zeros = np.zeros(36)
    return _t("nav_msgs/msg/Odometry")(
        header=header(odom.t, ODOM), child_frame_id=BASE,
        pose=_t("geometry_msgs/msg/PoseWithCovariance")(pose=pose(odom.x, odom.y, odom.yaw),
                                                        covariance=zeros),
        twist=_t("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=zeros))


def ground_truth(p: m.Pose):
    """``/ground_truth/pose``: the simulator's true pose, in ``map``."""
    return _t("geometry_msgs/msg/PoseStamped")(header=header(p.t, MAP),
                                               pose=pose(p.x, p.y, p.yaw))


def estimate(est: m.LocaliserPose, sigma_m: float, sigma_rad: float):
    """``/localiser/pose``: the estimate in ``map``, its covariance a diagonal of the
    given spreads (x, y, yaw; z and the tilts fixed, 0)."""
    cov = np.zeros(36)
    cov[0] = cov[7] = sigma_m ** 2
    cov[35] = sigma_rad ** 2
    return _t("geometry_msgs/msg/PoseWithCovarianceStamped")(
        header=header(est.t, MAP),
        pose=_t("geometry_msgs/msg/PoseWithCovariance")(pose=pose(est.x, est.y, est.yaw),
                                                        covariance=cov))


def map_to_odom(est: m.LocaliserPose, odom: m.Odometry) -> tuple[float, float, float]:
    """The ``map`` -> ``odom`` transform that puts ``base_link`` at the estimate:
    map_T_odom = map_T_base * inverse(odom_T_base)."""
    yaw = est.yaw - odom.yaw
    c, s = math.cos(yaw), math.sin(yaw)
    return (est.x - (c * odom.x - s * odom.y), est.y - (s * odom.x + c * odom.y),
            math.atan2(math.sin(yaw), math.cos(yaw)))


def clock(t_s: float):
    return _t("rosgraph_msgs/msg/Clock")(clock=stamp(t_s))


@dataclass(frozen=True)
class ScanShape:
    """How the 3-D scan is cut into a ``LaserScan``: the layer nearest the horizontal, seen
    from the sensor (``mount_x_m`` ahead of ``base_link``, ``mount_z_m`` up)."""

    mount_z_m: float
    elevation_rad: float      # the slice's elevation
    tolerance_rad: float      # points this close to it in elevation belong to it
    bins: int                 # readings over the full turn: the layer's rays
    range_min_m: float
    range_max_m: float
    angle_min_rad: float = -math.pi  # the azimuth of the layer's first ray
    mount_x_m: float = 0.0


def laser_scan(scan: m.LidarScan, shape: ScanShape, period_s: float):
    """``/scan`` in ``laser``: per reading (one per ray of the layer, the first at
    ``angle_min_rad``) the nearest planar range of the slice's points near its azimuth
    (``inf`` where it saw nothing)."""
    pts = np.asarray(scan.points, dtype=np.float64).reshape(-1, 3) - \
        (shape.mount_x_m, 0.0, 0.0)  # base_link -> the sensor's own origin
    planar = np.hypot(pts[:, 0], pts[:, 1])
    elevation = np.arctan2(pts[:, 2] - shape.mount_z_m, planar)
    keep = (np.abs(elevation - shape.elevation_rad) <= shape.tolerance_rad) & \
        (planar >= shape.range_min_m) & (planar <= shape.range_max_m)
    step = 2 * math.pi / shape.bins
    azimuth = np.arctan2(pts[keep, 1], pts[keep, 0])
    index = np.round((azimuth - shape.angle_min_rad) / step).astype(int) % shape.bins
    ranges = np.full(shape.bins, np.inf, dtype=np.float32)
    np.minimum.at(ranges, index, planar[keep].astype(np.float32))
    return _t("sensor_msgs/msg/LaserScan")(
        header=header(scan.t, LASER), angle_min=shape.angle_min_rad,
        angle_max=shape.angle_min_rad + (shape.bins - 1) * step,
        angle_increment=step, time_increment=0.0, scan_time=period_s,
        range_min=shape.range_min_m, range_max=shape.range_max_m, ranges=ranges,
        intensities=np.zeros(0, dtype=np.float32))


def point_cloud(scan: m.LidarScan):
    """``/points`` in ``base_link``: every point of every layer (x, y, z float32)."""
    pts = np.ascontiguousarray(np.asarray(scan.points, dtype="<f4").reshape(-1, 3))
    field = _t("sensor_msgs/msg/PointField")
    fields = [field(name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate("xyz")]
    return _t("sensor_msgs/msg/PointCloud2")(
        header=header(scan.t, BASE), height=1, width=len(pts), fields=fields,
        is_bigendian=False, point_step=12, row_step=12 * len(pts),
        data=pts.view(np.uint8).reshape(-1), is_dense=True)


def compressed_image(t_s: float, jpeg: bytes):
    return _t("sensor_msgs/msg/CompressedImage")(header=header(t_s, CAMERA), format="jpeg",
                                                 data=np.frombuffer(jpeg, dtype=np.uint8))


def occupancy_grid(occupied: np.ndarray, resolution_m: float, origin_xy: tuple[float, float]):
    """``/map``: ``occupied`` (rows along y, from the origin) as 100 (occupied) or 0 (free)."""
    rows, cols = occupied.shape
    info = _t("nav_msgs/msg/MapMetaData")(map_load_time=stamp(0.0), resolution=resolution_m,
                                          width=cols, height=rows,
                                          origin=pose(origin_xy[0], origin_xy[1], 0.0))
    data = np.where(occupied, 100, 0).astype(np.int8).reshape(-1)
    return _t("nav_msgs/msg/OccupancyGrid")(header=header(0.0, MAP), info=info, data=data)


def velocity(msg, ros_type: str) -> tuple[float, float, float]:
    """(vx, vy, wz) of a ``Twist`` or a ``TwistStamped``, base_link frame."""
    twist = msg.twist if ros_type.endswith("TwistStamped") else msg
    return float(twist.linear.x), float(twist.linear.y), float(twist.angular.z)
