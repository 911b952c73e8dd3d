"""Camera images off the wire: the pixels of a :class:`CameraImage` (JPEG or raw BGR)."""

from __future__ import annotations

import cv2
import numpy as np

from shared import messages as m


def decode_image(msg: m.CameraImage) -> np.ndarray:
    """The BGR pixels of a :class:`CameraImage`; a ``MessageError`` if they do not decode."""
    if msg.encoding == "bgr8":
        return np.frombuffer(msg.data, np.uint8).reshape(msg.height, msg.width, 3)
    img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_COLOR)
    if img is None or img.shape[:2] != (msg.height, msg.width):
        raise m.MessageError("CameraImage: data is not a JPEG of the stated size")
    return img
