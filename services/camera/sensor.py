"""The camera as a sensor part: one ``camera/image`` panorama per period, JPEG by default."""

from __future__ import annotations

import cv2
import numpy as np

from services.camera.model import CameraConfig, CameraModel
from shared import keys
from shared import messages as m
from shared.geometry import Pose2D
from shared.roles.sensor import SensorKind
from shared.world import World


def encode_image(img: np.ndarray, config: CameraConfig, t: float,
                 run: str = "") -> m.CameraImage:
    h, w = img.shape[:2]
    if config.encoding == "bgr8":
        return m.CameraImage(t=t, width=w, height=h, encoding="bgr8", data=img.tobytes(),
                             run=run)
    ok, data = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, config.jpeg_quality])
    if not ok:
        raise OSError("could not encode a JPEG image")
    return m.CameraImage(t=t, width=w, height=h, encoding="jpeg", data=data.tobytes(), run=run)


class CameraSensor:
    name = "camera"
    topic = keys.CAMERA_IMAGE

    def __init__(self, world: World, config: CameraConfig, seed: int) -> None:
        self.config = config
        self.period_s = 1.0 / config.rate_hz
        self.model = CameraModel(world, config)

    def sense(self, pose: m.Pose) -> m.CameraImage:
        img = self.model.render(Pose2D(pose.x, pose.y, pose.yaw))
        return encode_image(img, self.config, pose.t, pose.run)

    def close(self) -> None:
        self.model.close()


CAMERA = SensorKind("camera", CameraConfig, CameraSensor)
