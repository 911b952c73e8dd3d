"""Seeded random streams: one seed, one independent generator per named purpose.

Each consumer (start pose, odometry noise, LiDAR noise, ...) asks for its own
stream, so adding draws in one place never shifts the numbers in another.
"""

from __future__ import annotations

import zlib

import numpy as np

from shared.config import ConfigError


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator for ``name`` under ``seed``; same inputs, same draws, bit for bit."""
    if seed < 0:
        raise ConfigError(f"seed must be >= 0, got {seed}")
    key = (zlib.crc32(name.encode()),)
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
