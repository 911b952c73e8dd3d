"""A 360-degree colour camera (the original Camera360RGB), rendered by PyBullet.

The world (floor, walls, boxes and the coloured patches) is built into the camera's
own PyBullet client. Four pinhole views, 90 degrees each, are rendered from the
camera's pose and remapped once-computed into a cylindrical panorama: the centre
column looks along the robot's x axis, columns to the left look to its left, and the
two edges look behind it. Rows are uniform in the tangent of the elevation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from services.core.scene import OwnClient, build_scene, pb
from shared.config import doc, require
from shared.geometry import Pose2D
from shared.world import World

VIEWS = 4  # pinhole views of 90 degrees each


@dataclass(frozen=True)
class CameraConfig:
    """Panorama size, mount and rate; the defaults give 1.125 degrees per column."""

    rate_hz: float = doc(5.0, "images per sim second")
    width_px: int = doc(320, "panorama width (360 degrees)")
    height_px: int = doc(80, "panorama height")
    vertical_fov_rad: float = doc(1.0, "vertical field of view at the centre of each column")
    mount_x_m: float = doc(0.0, "camera position ahead of the base frame")
    mount_z_m: float = doc(1.2, "camera height above the floor")
    near_m: float = doc(0.05, "nearest rendered distance")
    far_m: float = doc(30.0, "farthest rendered distance")
    jpeg_quality: int = doc(90, "JPEG quality of the published image (1-100)")
    encoding: str = doc("jpeg", "jpeg or bgr8 (raw)")

    def __post_init__(self) -> None:
        checks = [(self.rate_hz > 0, "rate_hz must be > 0"),
                  (self.width_px >= 16 and self.width_px % VIEWS == 0,
                   f"width_px must be >= 16 and a multiple of {VIEWS}"),
                  (self.height_px >= 8, "height_px must be >= 8"),
                  (0.1 < self.vertical_fov_rad < 2.5, "vertical_fov_rad must be in (0.1, 2.5)"),
                  (0 < self.near_m < self.far_m, "need 0 < near_m < far_m"),
                  (self.mount_z_m > 0, "mount_z_m must be > 0"),
                  (1 <= self.jpeg_quality <= 100, "jpeg_quality must be in 1..100"),
                  (self.encoding in ("jpeg", "bgr8"), "encoding must be jpeg or bgr8")]
        require(self, checks)


def column_azimuth(config: CameraConfig) -> np.ndarray:
    """Azimuth (robot frame, rad) of each panorama column: +pi at the left edge, 0 centre."""
    u = np.arange(config.width_px) + 0.5
    return math.pi - 2.0 * math.pi * u / config.width_px


class CameraModel(OwnClient):
    """Renders panoramas (BGR, ``height x width x 3`` uint8) from ground-truth poses."""

    def __init__(self, world: World, config: CameraConfig | None = None) -> None:
        self.config = cfg = config or CameraConfig()
        self.view_w = cfg.width_px // VIEWS
        self.focal_px = (self.view_w / 2) / math.tan(math.pi / 4)  # 90 degrees across
        half_v = math.tan(cfg.vertical_fov_rad / 2)
        # square pixels; each view must reach the panorama's top row at its edges, where
        # a column's elevation is 1 / cos 45 degrees steeper in the pinhole image
        self.view_h = 2 * int(math.ceil(self.focal_px * half_v * math.sqrt(2)))
        self.view_fov_deg = math.degrees(2 * math.atan((self.view_h / 2) / self.focal_px))
        self._map_x, self._map_y = self._remap_tables(half_v)
        super().__init__()
        build_scene(self.client, world)
        self._proj = pb.computeProjectionMatrixFOV(
            fov=self.view_fov_deg, aspect=self.view_w / self.view_h, nearVal=cfg.near_m,
            farVal=cfg.far_m, physicsClientId=self.client)

    def _remap_tables(self, half_v: float) -> tuple[np.ndarray, np.ndarray]:
        """Where each panorama pixel lies in the four views laid side by side."""
        cfg = self.config
        az = column_azimuth(cfg)
        view = np.mod(np.round(az / (math.pi / 2)), VIEWS).astype(int)  # 0 ahead, 1 left...
        rel = az - view * (math.pi / 2)
        rel = (rel + math.pi) % (2 * math.pi) - math.pi
        f = self.focal_px
        x = self.view_w / 2 - f * np.tan(rel) + view * self.view_w - 0.5
        tan_el = half_v * (1 - 2 * (np.arange(cfg.height_px) + 0.5) / cfg.height_px)
        y = self.view_h / 2 - f * tan_el[:, None] / np.cos(rel)[None, :] - 0.5
        return (np.broadcast_to(x, (cfg.height_px, cfg.width_px)).astype(np.float32),
                y.astype(np.float32))

    def render(self, pose: Pose2D) -> np.ndarray:
        """The panorama seen by the camera on the robot at ``pose``."""
        cfg, c = self.config, self.client
        eye = pose.transform_points(np.array([[cfg.mount_x_m, 0.0]]))[0]
        eye3 = (float(eye[0]), float(eye[1]), cfg.mount_z_m)
        strips = []
        for k in range(VIEWS):
            yaw = pose.yaw + k * math.pi / 2
            target = (eye3[0] + math.cos(yaw), eye3[1] + math.sin(yaw), eye3[2])
            view = pb.computeViewMatrix(eye3, target, (0, 0, 1), physicsClientId=c)
            _, _, rgba, _, _ = pb.getCameraImage(
                self.view_w, self.view_h, view, self._proj, renderer=pb.ER_TINY_RENDERER,
                flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=c)
            strips.append(np.reshape(rgba, (self.view_h, self.view_w, 4))[:, :, 2::-1])
        return cv2.remap(np.hstack(strips), self._map_x, self._map_y, cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
