"""LiDAR scans of many rooms at once."""

from __future__ import annotations

import numpy as np

from services.lidar.model import LidarModel
from shared.geometry import Pose2D


def cast_scans(models: list[LidarModel], poses: list[Pose2D]) -> list[np.ndarray]:
    """Each model's scan from its pose, its noise drawn from the model's own stream."""
    return [model.scan(pose) for model, pose in zip(models, poses, strict=True)]
