"""Wire messages: one frozen dataclass per message, encoded as msgpack maps.

The codec and its checks live in :mod:`shared.wire`; this module is the catalogue.
Units are SI and frames REP-103 (x forward, y left, z up, yaw counter-clockwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.wire import (
    INT64_MAX,
    POSITION_MAX_M,
    SCHEMA_VERSION,
    SPEED_MAX_MPS,
    TIME_MAX_S,
    YAW_RATE_MAX_RADPS,
    ArrayMessage,
    Message,
    MessageError,
    wire_field,
)

__all__ = ["SCHEMA_VERSION", "ArrayMessage", "Message", "MessageError", "wire_field"]

P, V, W = POSITION_MAX_M, SPEED_MAX_MPS, YAW_RATE_MAX_RADPS
YAW_MAX_RAD = 2 * np.pi  # headings are sent wrapped into [-pi, pi); up to one turn more passes
COUNT_MAX = INT64_MAX

@dataclass(frozen=True, kw_only=True)
class Clock(Message):
    """Simulation clock tick."""

    speed: float = wire_field("", "sim seconds per wall second; 0 = as fast as possible", lo=0.0,
                              hi=1e4)
    run: str = wire_field("", "the simulator run's identity: a new one when the sim restarts",
                          "", max_len=64)
    world: str = wire_field("", "the world the live simulator runs (its name, or the file's)",
                            "", max_len=256)


@dataclass(frozen=True, kw_only=True)
class Pose(Message):
    """Ground-truth pose in the world frame and velocity in the robot frame."""

    x: float = wire_field("m", "position x, world frame", lo=-P, hi=P)
    y: float = wire_field("m", "position y, world frame", lo=-P, hi=P)
    yaw: float = wire_field("rad", "heading, counter-clockwise from world x, in [-pi, pi)",
                            lo=-YAW_MAX_RAD, hi=YAW_MAX_RAD)
    vx: float = wire_field("m/s", "forward velocity, robot frame", lo=-V, hi=V)
    vy: float = wire_field("m/s", "leftward velocity, robot frame", lo=-V, hi=V)
    wz: float = wire_field("rad/s", "yaw rate, counter-clockwise", lo=-W, hi=W)
    run: str = wire_field("", "the simulator run's identity: a new one when the sim restarts",
                          "", max_len=64)
    driven_by: str = wire_field("", "the command source driving the base at t: auto, teleop, "
                                    "or empty (no fresh command: braking or standing)", "",
                                max_len=16)


@dataclass(frozen=True, kw_only=True)
class Odometry(Pose):
    """Wheel odometry in the odom frame (origin where the robot started); it drifts."""


@dataclass(frozen=True, kw_only=True)
class Contact(Message):
    """The robot's body began touching a wall or obstacle."""

    x: float = wire_field("m", "contact point x, world frame", lo=-P, hi=P)
    y: float = wire_field("m", "contact point y, world frame", lo=-P, hi=P)
    count: int = wire_field("", "contacts begun since the start", lo=0, hi=COUNT_MAX)
    run: str = wire_field("", "the simulator run's identity, as on sim/pose", "",
                          max_len=64)


@dataclass(frozen=True, kw_only=True)
class VelocityCommand(Message):
    """Desired base velocity in the robot frame."""

    vx: float = wire_field("m/s", "forward velocity", lo=-V, hi=V)
    vy: float = wire_field("m/s", "leftward velocity", lo=-V, hi=V)
    wz: float = wire_field("rad/s", "yaw rate, counter-clockwise", lo=-W, hi=W)


@dataclass(frozen=True, kw_only=True)
class EmergencyStop(Message):
    """Latch or release the base's emergency stop."""

    engaged: int = wire_field("", "1: brake to zero and ignore every command; 0: release", lo=0,
                              hi=1)


@dataclass(frozen=True, kw_only=True)
class ControllerState(Message):
    """What an autonomous controller decided on its latest input."""

    state: str = wire_field("", "behaviour state, e.g. SPIRAL, TURN, FORWARD, FOLLOW_WALL",
                            max_len=64)
    vx: float = wire_field("m/s", "commanded forward velocity", lo=-V, hi=V)
    vy: float = wire_field("m/s", "commanded leftward velocity", lo=-V, hi=V)
    wz: float = wire_field("rad/s", "commanded yaw rate", lo=-W, hi=W)


@dataclass(frozen=True, kw_only=True)
class CoverageStats(Message):
    """Progress of a coverage trial, from ground truth."""

    elapsed: float = wire_field("s", "sim time since the trial started", lo=0.0, hi=TIME_MAX_S)
    remaining: float = wire_field("s", "sim time left in the trial", lo=0.0, hi=TIME_MAX_S)
    tiles_pct: float = wire_field("%", "0.5 m tiles visited by the robot centre, "
                                  "of all room tiles", lo=0.0, hi=100.0)
    swept_pct: float = wire_field("%", "floor swept by the footprint, "
                                  "of the reachable free floor", lo=0.0, hi=100.0)
    distance_m: float = wire_field("m", "distance travelled by the robot centre", lo=0.0, hi=1e9)
    contacts: int = wire_field("", "contacts with walls or boxes so far", lo=0, hi=COUNT_MAX)


@dataclass(frozen=True, kw_only=True, eq=False)
class LidarScan(ArrayMessage):
    """One 3D LiDAR sweep: hit points in the robot frame (z up from the floor)."""

    n: int = wire_field("", "number of points", lo=0)
    points: np.ndarray = wire_field("m", "n*3 little-endian float32, x y z per point, robot frame")
    layers: int = wire_field("", "number of vertical layers of the sensor", lo=1, hi=4096)
    range_max: float = wire_field("m", "maximum range of the sensor", lo=0.0, hi=P)
    run: str = wire_field("", "the simulator run of the pose it was sensed from", "",
                          max_len=64)

    def _validate(self) -> None:
        if self.n != len(self.points):
            raise MessageError(f"LidarScan: n={self.n} but {len(self.points)} points given")


@dataclass(frozen=True, kw_only=True, eq=False)
class LocaliserPose(ArrayMessage):
    """The localiser's pose estimate for one scan (world frame), stamped with the scan's t."""

    x: float = wire_field("m", "estimated position x, world frame", lo=-P, hi=P)
    y: float = wire_field("m", "estimated position y, world frame", lo=-P, hi=P)
    yaw: float = wire_field("rad", "estimated heading", lo=-YAW_MAX_RAD, hi=YAW_MAX_RAD)
    valid: int = wire_field("", "1 if a correction was accepted on this scan", lo=0, hi=1)
    ambiguous: int = wire_field("", "1 if other poses explain the scan as well (room symmetry)",
                                lo=0, hi=1)
    alternatives: np.ndarray = wire_field("m, m, rad", "n*3 float32: x y yaw of the other poses",
                                          max_len=4096)
    matches: int = wire_field("", "corner pairs used", lo=0, hi=1_000_000)
    max_match_error_m: float = wire_field("m", "largest matched-pair distance after the update",
                                          lo=0.0, hi=P)
    residual_m: float = wire_field("m", "mean distance of the matched pairs after the update",
                                   lo=0.0, hi=P)
    solve_ms: float = wire_field("ms", "time the localiser took for this scan (wall clock)",
                                 lo=0.0, hi=1e7)



@dataclass(frozen=True, kw_only=True, eq=False)
class LocaliserFeatures(ArrayMessage):
    """What the localiser saw on one scan, robot frame, for viewers."""

    lines: np.ndarray = wire_field("m", "2n*3 float32: the two endpoints (x y 0) of each wall line")
    corners: np.ndarray = wire_field("m", "n*3 float32: detected corners (x y 0)")
    model: np.ndarray = wire_field("m", "n*3 float32: the map's corners as the estimate sees them")
    pairs: np.ndarray = wire_field("", "n*3 float32: (corner index, model index, distance m)",
                                   hi=1e6)


@dataclass(frozen=True, kw_only=True, eq=False)
class ControllerMarkers(ArrayMessage):
    """What a controller perceives and aims at, for viewers (like RViz markers)."""

    points: np.ndarray = wire_field("m", "n*3 float32: named points (x y z), robot frame")
    labels: str = wire_field("", "comma-separated name of each point, e.g. centre,target",
                             max_len=4096)
    segments: np.ndarray = wire_field("m", "2n*3 float32: endpoints of each segment, robot frame")
    image_boxes: np.ndarray = wire_field("px", "2n*3 float32: (u0 v0 0), (u1 v1 0) per box "
                                         "on the camera panorama", hi=1e5)

    def _validate(self) -> None:
        names = self.labels.split(",") if self.labels else []
        if len(names) != len(self.points):
            raise MessageError(f"ControllerMarkers: {len(self.points)} points but "
                               f"{len(names)} labels")
        if len(self.segments) % 2 or len(self.image_boxes) % 2:
            raise MessageError("ControllerMarkers: segments and image_boxes need row pairs")


@dataclass(frozen=True, kw_only=True)
class CameraImage(Message):
    """One 360-degree colour panorama; the centre column looks along the robot's x axis."""

    width: int = wire_field("px", "image width (360 degrees)", lo=1, hi=16384)
    height: int = wire_field("px", "image height", lo=1, hi=16384)
    encoding: str = wire_field("", "jpeg, or bgr8 (height*width*3 bytes, row major)", max_len=8)
    data: bytes = wire_field("", "the encoded image")
    run: str = wire_field("", "the simulator run of the pose it was rendered from", "",
                          max_len=64)

    def _validate(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.encoding not in ("jpeg", "bgr8"):
            raise MessageError("CameraImage: width and height must be > 0 and encoding "
                               "jpeg or bgr8")
        if self.encoding == "bgr8" and len(self.data) != self.width * self.height * 3:
            raise MessageError(f"CameraImage: bgr8 needs {self.width * self.height * 3} "
                               f"bytes, got {len(self.data)}")


@dataclass(frozen=True, kw_only=True)
class SyncTrial(Message):
    """A synchronous trial begins: a controller resets and answers each scan from now on."""

    trial_id: str = wire_field("", "the trial's id")
    seed: int = wire_field("", "the trial's seed (for the controller's own random draws)", lo=0,
                           hi=COUNT_MAX)
    world: str = wire_field("", "the world's name")


@dataclass(frozen=True, kw_only=True)
class ServiceStatus(Message):
    """A service's health, once a second of wall time (``t``: the newest sim time it saw)."""

    service: str = wire_field("", "the service's name")
    uptime_s: float = wire_field("s", "wall time since the service started", lo=0.0, hi=TIME_MAX_S)
    busy_pct: float = wire_field("%", "share of the last second spent handling messages", lo=0.0,
                                 hi=100.0)
    received: int = wire_field("", "messages taken in since the start", lo=0, hi=COUNT_MAX)
    published: int = wire_field("", "messages put out since the start", lo=0, hi=COUNT_MAX)
    malformed: int = wire_field("", "payloads that did not decode, dropped", lo=0, hi=COUNT_MAX)
    dropped: int = wire_field("", "messages dropped unseen because the loop fell behind", lo=0,
                              hi=COUNT_MAX)
    oversized: int = wire_field("", "payloads over the size limit, dropped unread", lo=0,
                                hi=COUNT_MAX)
    restarts: int = wire_field("", "simulator restarts this service has seen and reset for",
                               lo=0, hi=COUNT_MAX)
    inputs: str = wire_field("", "JSON map: each input key's leaf -> messages taken in",
                             max_len=65536)
    errors: int = wire_field("", "messages whose handling raised (a bug): dropped, logged", 0,
                             lo=0, hi=COUNT_MAX)
    foreign: int = wire_field("", "messages set aside as another simulator run's, out of "
                              "order, or a stray leap in time (see the README)", 0, lo=0,
                              hi=COUNT_MAX)
