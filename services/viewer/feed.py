"""What the web view shows, worked out from bus messages (pure: no sockets, no Zenoh).

The shell hands every received sample to :meth:`ViewFeed.take` and asks for a
:meth:`ViewFeed.frame` at display rate. A frame is a JSON-ready dict holding only
the latest of each thing, decimated (LiDAR points thinned to ``points_max``), so
its size does not grow with the bus's message rate. The trail and the camera
image are handed out per page (:meth:`trail_since`, :meth:`camera`) because each
page has seen a different part of them.
"""

from __future__ import annotations

import base64
import math
from collections import deque
from dataclasses import dataclass, field

import cv2
import numpy as np

from services.viewer.world_json import world_json
from shared import keys
from shared import messages as m
from shared.config import check_numbers, doc
from shared.geometry import Pose2D
from shared.tiles import room_tiles
from shared.world import World


@dataclass(frozen=True)
class FeedConfig:
    """How much the page is sent."""

    rate_hz: float = doc(25.0, "frames per second sent to each page")
    points_max: int = doc(1500, "LiDAR points per frame at most (evenly thinned)")
    trail_step_m: float = doc(0.02, "distance between stored trail points")
    error_window_s: float = doc(15.0, "sim seconds of localiser error in the plot")
    rate_window_s: float = doc(2.0, "wall seconds over which message rates are averaged")

    def __post_init__(self) -> None:
        check_numbers(self)


@dataclass
class KeyStats:
    """Arrivals, sequence gaps (messages lost on the way) and malformed samples of one key."""

    count: int = 0
    malformed: int = 0
    gaps: int = 0
    last_seq: int | None = None
    arrivals: deque = field(default_factory=deque)

    def arrived(self, now_s: float, seq: int | None, window_s: float) -> None:
        self.count += 1
        self.arrivals.append(now_s)
        while self.arrivals and self.arrivals[0] < now_s - window_s:
            self.arrivals.popleft()
        if seq is not None:
            if self.last_seq is not None and seq > self.last_seq + 1:
                self.gaps += seq - self.last_seq - 1
            self.last_seq = seq  # a restarted publisher counts from 0 again: no gap

    def rate_hz(self, now_s: float, window_s: float) -> float:
        recent = [a for a in self.arrivals if a >= now_s - window_s]
        return len(recent) / window_s


def b64_points(points: np.ndarray, columns: int = 2, limit: int | None = None) -> str:
    """The first ``columns`` of each point as base64 little-endian float32, evenly thinned."""
    pts = np.asarray(points, dtype="<f4")[:, :columns]
    if limit is not None and len(pts) > limit:
        pts = pts[np.linspace(0, len(pts) - 1, limit).astype(int)]
    return base64.b64encode(np.ascontiguousarray(pts).tobytes()).decode("ascii")


def _xy(points: np.ndarray) -> list[list[float]]:
    return [[round(float(p[0]), 3), round(float(p[1]), 3)] for p in points]


class ViewFeed:
    """The latest of everything the page draws, plus trail, tiles, errors and key stats."""

    def __init__(self, world: World, config: FeedConfig | None = None) -> None:
        self.world, self.config = world, config or FeedConfig()
        self.tiles = room_tiles(world)
        self.visited: set[tuple[int, int, int]] = set()
        self.latest: dict[keys.Topic, m.Message] = {}
        self.stats: dict[str, KeyStats] = {}
        self.services: dict[str, bool] = {}
        self.trail: list[list[float]] = []
        self.errors: deque[tuple[float, float]] = deque()
        self.odom_to_world: Pose2D | None = None
        self.camera_seq = 0
        self._camera_jpeg: tuple[int, str] | None = None
        self.unknown = 0  # samples on keys outside the key table
        self.sim_t = 0.0  # the newest sim time seen
        self.recent_poses: deque[m.Pose] = deque(maxlen=256)  # to draw a scan where it was taken
        self.teleop_at_s = -math.inf  # when the last cmd/teleop arrived (from any client)

    def take(self, key: str, payload: bytes, now_s: float) -> None:
        """One received sample: decoded, counted and folded into the view."""
        topic = keys.topic_for_key(key)
        stats = self.stats.setdefault(key, KeyStats())
        if topic is None:
            self.unknown += 1
            stats.arrived(now_s, None, self.config.rate_window_s)
            return
        try:
            msg = topic.message.from_bytes(payload)
        except m.MessageError:
            stats.malformed += 1
            stats.arrived(now_s, None, self.config.rate_window_s)
            return
        stats.arrived(now_s, msg.seq, self.config.rate_window_s)
        self.latest[topic] = msg
        self.sim_t = max(self.sim_t, msg.t)
        if topic is keys.POSE:
            self._pose(msg)
        elif topic is keys.ODOM and self.odom_to_world is None and keys.POSE in self.latest:
            truth = self.latest[keys.POSE]
            self.odom_to_world = Pose2D(truth.x, truth.y, truth.yaw).compose(
                Pose2D(msg.x, msg.y, msg.yaw).inverse())
        elif topic is keys.LOCALISER_POSE:
            self.errors.append((msg.t, msg.max_match_error_m if msg.valid else math.nan))
            while self.errors and self.errors[0][0] < msg.t - self.config.error_window_s:
                self.errors.popleft()
        elif topic is keys.CAMERA_IMAGE:
            self.camera_seq += 1
        elif topic is keys.CMD_TELEOP:
            self.teleop_at_s = now_s

    def _pose(self, pose: m.Pose) -> None:
        self.recent_poses.append(pose)
        if not self.trail or math.dist(self.trail[-1], (pose.x, pose.y)) >= \
                self.config.trail_step_m:
            self.trail.append([round(pose.x, 3), round(pose.y, 3)])
        for i, grid in enumerate(self.tiles):
            tile = grid.tile_of(pose.x, pose.y)
            if tile is not None:
                self.visited.add((i, *tile))

    def service(self, name: str, alive: bool) -> None:
        self.services[name] = alive

    def hello(self) -> dict:
        """What a page needs once: the world and the tile grids."""
        grids = [{"origin": list(g.origin), "tile_m": g.tile_m, "shape": list(g.shape)}
                 for g in self.tiles]
        return {"type": "hello", "world": world_json(self.world), "tiles": grids}

    def trail_since(self, start: int) -> list[list[float]]:
        return self.trail[start:]

    def camera(self) -> dict | None:
        """The latest panorama as a JPEG data URL (encoded once per image), with its size."""
        image = self.latest.get(keys.CAMERA_IMAGE)
        if image is None:
            return None
        if self._camera_jpeg is None or self._camera_jpeg[0] != self.camera_seq:
            data = image.data
            if image.encoding == "bgr8":
                pixels = np.frombuffer(data, np.uint8).reshape(image.height, image.width, 3)
                data = cv2.imencode(".jpg", pixels)[1].tobytes()
            self._camera_jpeg = (self.camera_seq, base64.b64encode(data).decode("ascii"))
        return {"id": self.camera_seq, "t": image.t, "width": image.width,
                "height": image.height, "jpeg": self._camera_jpeg[1]}

    def frame(self, now_s: float) -> dict:
        """Everything drawn this frame, JSON-ready."""
        get = self.latest.get
        out: dict = {"type": "frame", "t": self.sim_t}
        if (pose := get(keys.POSE)) is not None:
            out["pose"] = {k: round(getattr(pose, k), 4)
                           for k in ("x", "y", "yaw", "vx", "vy", "wz")}
        if (odom := get(keys.ODOM)) is not None and self.odom_to_world is not None:
            ghost = self.odom_to_world.compose(Pose2D(odom.x, odom.y, odom.yaw))
            out["odom"] = {"x": round(ghost.x, 4), "y": round(ghost.y, 4),
                           "yaw": round(ghost.yaw, 4)}
        if (scan := get(keys.SCAN)) is not None:
            out["scan"] = {"t": scan.t, "n": scan.n, "range_max": scan.range_max,
                           "xy": b64_points(scan.points, 2, self.config.points_max)}
            if self.recent_poses:  # the truth when the scan was taken, not the newest
                at = min(self.recent_poses, key=lambda p: abs(p.t - scan.t))
                out["scan"]["pose"] = {"x": at.x, "y": at.y, "yaw": at.yaw}
        if (est := get(keys.LOCALISER_POSE)) is not None:
            out["localiser"] = {"x": est.x, "y": est.y, "yaw": est.yaw, "valid": est.valid,
                                "ambiguous": est.ambiguous, "matches": est.matches,
                                "max_match_error_m": est.max_match_error_m,
                                "errors": [[t, None if math.isnan(e) else round(e, 4)]
                                           for t, e in self.errors]}
        if (feat := get(keys.LOCALISER_FEATURES)) is not None:
            out["features"] = {"lines": _xy(feat.lines), "corners": _xy(feat.corners),
                               "model": _xy(feat.model),
                               "pairs": [[int(a), int(b)] for a, b, _ in feat.pairs]}
        if (marks := get(keys.CONTROLLER_MARKERS)) is not None:
            labels = marks.labels.split(",") if marks.labels else []
            out["markers"] = {"points": dict(zip(labels, _xy(marks.points), strict=True)),
                              "segments": _xy(marks.segments),
                              "boxes": _xy(marks.image_boxes), "t": marks.t}
        if (state := get(keys.CONTROLLER_STATE)) is not None:
            out["controller"] = {"state": state.state, "vx": state.vx, "vy": state.vy,
                                 "wz": state.wz}
        if (cov := get(keys.COVERAGE_STATS)) is not None:
            out["coverage"] = {k: getattr(cov, k) for k in (
                "elapsed", "remaining", "tiles_pct", "swept_pct", "distance_m", "contacts")}
        if (cmd := get(keys.CMD_TELEOP)) is not None:  # any client's, this page's included
            out["teleop"] = {"vx": cmd.vx, "vy": cmd.vy, "wz": cmd.wz,
                             "age_s": round(now_s - self.teleop_at_s, 2)}
        if (estop := get(keys.CMD_ESTOP)) is not None:
            out["estop"] = bool(estop.engaged)
        out["tiles"] = sorted(self.visited)
        out["trail_len"] = len(self.trail)
        out["camera_id"] = self.camera_seq
        window = self.config.rate_window_s
        out["keys"] = [{"key": k, "rate_hz": round(s.rate_hz(now_s, window), 1),
                        "count": s.count, "gaps": s.gaps, "malformed": s.malformed}
                       for k, s in sorted(self.stats.items())]
        out["services"] = sorted(n for n, alive in self.services.items() if alive)
        return out
