"""LiDAR scans of many rooms at once."""

from __future__ import annotations

import numpy as np


def cast_scans(rooms) -> list[np.ndarray]:
    """Each room's scan from its ``scan_pose``, drawn from its LiDAR's own stream."""
    return [room.lidar.scan(room.scan_pose) for room in rooms]
