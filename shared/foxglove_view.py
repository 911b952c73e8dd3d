"""zencomp messages as Foxglove's well-known schemas, for recordings and the live bridge.

Each zencomp key maps to a Foxglove topic named ``/<key>``: scans as ``PointCloud`` (in
``base_link``), poses as ``PoseInFrame`` (ground truth and the localiser in ``world``,
odometry in ``odom``), the camera as ``CompressedImage``, the localiser's lines and
corners as a ``SceneUpdate``, and the numeric fields of stats and states as JSON. The
frame tree goes on ``/tf``: world -> base_link (ground truth), world -> odom (the odom
frame's origin: the pose where the sim's run began), base_link -> lidar. The world's
walls and boxes are a ``SceneUpdate`` on ``/world``, the tiles visited so far (the
coverage evaluator's grid) one on ``/robot/<id>/coverage/tiles``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any

import foxglove.messages as fm

from shared import messages as m
from shared.config import check_numbers
from shared.tiles import TileGrid, room_tiles
from shared.world import World

WORLD_FRAME, ODOM_FRAME, BASE_FRAME, LIDAR_FRAME = "world", "odom", "base_link", "lidar"
TF_TOPIC, WORLD_TOPIC = "/tf", "/world"
JSON_MESSAGES = (m.Clock, m.ControllerState, m.CoverageStats, m.Contact, m.VelocityCommand,
                 m.EmergencyStop, m.ServiceStatus, m.SyncTrial)


@dataclass(frozen=True)
class FoxgloveConfig:
    """Geometry the messages do not carry: where the (default) LiDAR sits on the base."""

    lidar_mount_x_m: float = 0.10
    lidar_mount_z_m: float = 0.45

    def __post_init__(self) -> None:
        check_numbers(self)


def timestamp(t_s: float) -> fm.Timestamp:
    sec = math.floor(t_s)
    return fm.Timestamp(sec=sec, nsec=min(999_999_999, round((t_s - sec) * 1e9)))


def quaternion(yaw_rad: float) -> fm.Quaternion:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(yaw_rad / 2), w=math.cos(yaw_rad / 2))


def pose3(x: float, y: float, yaw_rad: float, z: float = 0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=z), orientation=quaternion(yaw_rad))


def transform(t_s: float, parent: str, child: str, x: float, y: float, yaw_rad: float,
              z: float = 0.0) -> fm.FrameTransform:
    return fm.FrameTransform(timestamp=timestamp(t_s), parent_frame_id=parent,
                             child_frame_id=child, translation=fm.Vector3(x=x, y=y, z=z),
                             rotation=quaternion(yaw_rad))


def _cube(center: tuple[float, float], size: tuple[float, float, float], yaw_rad: float,
          rgba: tuple[float, float, float, float]) -> fm.CubePrimitive:
    return fm.CubePrimitive(pose=pose3(center[0], center[1], yaw_rad, size[2] / 2),
                            size=fm.Vector3(x=size[0], y=size[1], z=size[2]),
                            color=fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))


def world_scene(world: World, t_s: float = 0.0) -> fm.SceneUpdate:
    """The walls (grey) and boxes (brown) as cubes in the world frame."""
    walls = [_cube(w.center, (w.length_m, w.thickness_m, w.height_m), w.yaw_rad,
                   (0.6, 0.6, 0.65, 1.0)) for w in world.walls]
    boxes = [_cube(b.center, b.size_m, b.yaw_rad, (0.55, 0.4, 0.25, 1.0)) for b in world.boxes]
    entity = fm.SceneEntity(timestamp=timestamp(t_s), frame_id=WORLD_FRAME,
                            id=f"world/{world.name}", cubes=walls + boxes)
    return fm.SceneUpdate(entities=[entity])


def point_cloud(scan: m.LidarScan) -> fm.PointCloud:
    """The scan's float32 x y z points as they are on the wire (12-byte stride)."""
    f32 = fm.PackedElementFieldNumericType.Float32
    fields = [fm.PackedElementField(name=n, offset=4 * i, type=f32)
              for i, n in enumerate("xyz")]
    return fm.PointCloud(timestamp=timestamp(scan.t), frame_id=BASE_FRAME, pose=pose3(0, 0, 0),
                         point_stride=12, fields=fields, data=scan.points.tobytes())


def _points(rows: Any) -> list[fm.Point3]:
    return [fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in rows]


def features_scene(msg: m.LocaliserFeatures) -> fm.SceneUpdate:
    """Wall lines (cyan), detected corners (orange) and model corners (white), robot frame."""
    lines = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList, pose=pose3(0, 0, 0),
                             thickness=0.03, scale_invariant=False,
                             points=_points(msg.lines), color=fm.Color(r=0, g=0.8, b=0.9, a=1))

    def dots(rows: Any, rgba: tuple[float, ...]) -> list[fm.SpherePrimitive]:
        return [fm.SpherePrimitive(pose=pose3(float(p[0]), float(p[1]), 0.0),
                                   size=fm.Vector3(x=0.12, y=0.12, z=0.12),
                                   color=fm.Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]))
                for p in rows]

    entity = fm.SceneEntity(timestamp=timestamp(msg.t), frame_id=BASE_FRAME,
                            id="localiser/features", lines=[lines],
                            spheres=dots(msg.corners, (1, 0.55, 0, 1))
                            + dots(msg.model, (1, 1, 1, 0.6)))
    return fm.SceneUpdate(entities=[entity])


def tiles_scene(grids: list[TileGrid], visited: set[tuple[int, int, int]],
                t_s: float) -> fm.SceneUpdate:
    """The visited tiles (room, row, col) as flat green squares on the floor."""
    cubes = []
    for room, row, col in sorted(visited):
        grid = grids[room]
        x0, y0 = grid.origin
        centre = (x0 + (col + 0.5) * grid.tile_m, y0 + (row + 0.5) * grid.tile_m)
        cubes.append(_cube(centre, (grid.tile_m * 0.94, grid.tile_m * 0.94, 0.01), 0.0,
                           (0.2, 0.8, 0.3, 0.35)))
    return fm.SceneUpdate(entities=[fm.SceneEntity(
        timestamp=timestamp(t_s), frame_id=WORLD_FRAME, id="coverage/tiles", cubes=cubes)])


@dataclass(frozen=True)
class JsonFields:
    """A message's plottable fields for a JSON channel, under the message's type name (the
    schema name Foxglove shows, e.g. ``zencomp.CoverageStats``)."""

    type_name: str
    fields: dict[str, Any]

    def schema_json(self) -> bytes:
        """A JSON Schema of the fields, as the channel's schema."""
        kinds = {bool: "boolean", int: "integer", float: "number", str: "string"}
        properties = {k: {"type": kinds[type(v)]} for k, v in self.fields.items()}
        return json.dumps({"title": self.type_name, "type": "object",
                           "properties": properties}, sort_keys=True).encode()


def numeric_fields(msg: m.Message) -> JsonFields:
    """The fields a plot can use (numbers and short strings), for the JSON channels."""
    return JsonFields(f"zencomp.{type(msg).__name__}",
                      {k: v for k, v in msg.to_dict().items() if isinstance(v, int | float | str)})


@dataclass
class FoxgloveView:
    """Turns each zencomp message into the Foxglove messages that show it."""

    world: World | None = None
    config: FoxgloveConfig = field(default_factory=FoxgloveConfig)
    _run: str | None = None
    _visited: set[tuple[int, int, int]] = field(default_factory=set)

    def __post_init__(self) -> None:
        self._grids = room_tiles(self.world) if self.world is not None else []

    def static(self, t_s: float = 0.0) -> list[tuple[str, Any]]:
        """What holds for the whole run: the world scene and base_link -> lidar."""
        out: list[tuple[str, Any]] = [(TF_TOPIC, transform(
            t_s, BASE_FRAME, LIDAR_FRAME, self.config.lidar_mount_x_m, 0.0, 0.0,
            self.config.lidar_mount_z_m))]
        if self.world is not None:
            out.append((WORLD_TOPIC, world_scene(self.world, t_s)))
        return out

    def convert(self, key: str, msg: m.Message) -> list[tuple[str, Any]]:
        """(Foxglove topic, message) pairs for one zencomp message on ``key``."""
        topic = "/" + key
        if isinstance(msg, m.Odometry):
            return [(topic, fm.PoseInFrame(timestamp=timestamp(msg.t), frame_id=ODOM_FRAME,
                                           pose=pose3(msg.x, msg.y, msg.yaw)))]
        if isinstance(msg, m.Pose):
            out = [(topic, fm.PoseInFrame(timestamp=timestamp(msg.t), frame_id=WORLD_FRAME,
                                          pose=pose3(msg.x, msg.y, msg.yaw))),
                   (TF_TOPIC, transform(msg.t, WORLD_FRAME, BASE_FRAME, msg.x, msg.y,
                                        msg.yaw))]
            if msg.run != self._run:  # a new run: odometry and coverage start again
                self._run = msg.run
                self._visited.clear()
                out.append((TF_TOPIC, transform(msg.t, WORLD_FRAME, ODOM_FRAME, msg.x, msg.y,
                                                msg.yaw)))
            new = {(i, *tile) for i, g in enumerate(self._grids)
                   if (tile := g.tile_of(msg.x, msg.y)) is not None} - self._visited
            if new:
                self._visited |= new
                out.append((topic.rsplit("/sim/pose", 1)[0] + "/coverage/tiles",
                            tiles_scene(self._grids, self._visited, msg.t)))
            return out
        if isinstance(msg, m.LidarScan):
            return [(topic, point_cloud(msg))]
        if isinstance(msg, m.LocaliserPose):
            return [(topic, fm.PoseInFrame(timestamp=timestamp(msg.t), frame_id=WORLD_FRAME,
                                           pose=pose3(msg.x, msg.y, msg.yaw))),
                    (topic + "/stats", numeric_fields(msg))]
        if isinstance(msg, m.LocaliserFeatures):
            return [(topic, features_scene(msg))]
        if isinstance(msg, m.CameraImage):
            if msg.encoding == "jpeg":
                return [(topic, fm.CompressedImage(timestamp=timestamp(msg.t),
                                                   frame_id=BASE_FRAME, data=msg.data,
                                                   format="jpeg"))]
            return [(topic, fm.RawImage(timestamp=timestamp(msg.t), frame_id=BASE_FRAME,
                                        width=msg.width, height=msg.height, encoding="bgr8",
                                        step=msg.width * 3, data=msg.data))]
        if isinstance(msg, JSON_MESSAGES):
            return [(topic, numeric_fields(msg))]
        return []
