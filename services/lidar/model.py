"""Ray-cast model of a multi-layer 3D LiDAR (the original Lidar3D).

The world is static and holds no robot, so rays never hit the robot itself. Two
casters give the same hits (within a micrometre): ``boxes``, exact slab tests in
numpy (the default, several times faster), and ``pybullet``, PyBullet's batched ray
test on the scene as one triangle mesh in a client of its own. Returns hit points in
the robot frame (x forward, y left, z up from the floor) with seeded range noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.core.scene import OwnClient, build_mesh_scene, pb
from services.lidar.boxes import BoxCaster
from shared.config import doc, require
from shared.geometry import Pose2D
from shared.schedule import CONTROL_PERIOD_S
from shared.seeding import stream
from shared.world import World


@dataclass(frozen=True)
class LidarConfig:
    """Sensor geometry, timing and noise; angles in radians, robot-frame mount."""

    rate_hz: float = doc(1.0 / CONTROL_PERIOD_S, "scans per sim second")
    layers: int = doc(3, "vertical layers")
    horizontal_samples: int = doc(240, "rays per layer over 360 degrees")
    elevation_min_rad: float = doc(-0.1, "elevation of the lowest layer")
    elevation_max_rad: float = doc(0.1, "elevation of the highest layer")
    mount_x_m: float = doc(0.10, "sensor position ahead of the base frame")
    mount_z_m: float = doc(0.45, "sensor height above the floor")
    range_min_m: float = doc(0.1, "closest range reported")
    range_max_m: float = doc(12.0, "farthest range reported")
    noise_sigma_m: float = doc(0.01, "Gaussian range noise, 1 sigma")
    dropout_prob: float = doc(0.0, "probability that a hit is lost")
    min_point_z_m: float = doc(0.05, "points lower than this (floor returns) are dropped")
    caster: str = doc("boxes", "ray caster: boxes (exact, numpy) or pybullet (its ray test)")
    threads: int = doc(1, "PyBullet ray-casting threads (0 = all cores)")

    def __post_init__(self) -> None:
        checks = [
            (self.rate_hz > 0, "rate_hz must be > 0"),
            (self.layers >= 1, "layers must be >= 1"),
            (self.horizontal_samples >= 4, "horizontal_samples must be >= 4"),
            (self.layers * self.horizontal_samples <= 16_000,
             "layers * horizontal_samples must be <= 16000 (one PyBullet ray batch)"),
            (-math.pi / 2 <= self.elevation_min_rad <= self.elevation_max_rad <= math.pi / 2,
             "need -pi/2 <= elevation_min_rad <= elevation_max_rad <= pi/2"),
            (self.layers > 1 or self.elevation_min_rad == self.elevation_max_rad,
             "a single layer needs elevation_min_rad == elevation_max_rad"),
            (0 <= self.range_min_m < self.range_max_m, "need 0 <= range_min_m < range_max_m"),
            (self.noise_sigma_m >= 0, "noise_sigma_m must be >= 0"),
            (0 <= self.dropout_prob < 1, "dropout_prob must be in [0, 1)"),
            (self.mount_z_m > 0, "mount_z_m must be > 0"),
            (self.threads >= 0, "threads must be >= 0 (0 = all cores)"),
            (self.caster in CASTERS, f"caster must be one of {sorted(CASTERS)}"),
        ]
        require(self, checks)

    @property
    def rays(self) -> int:
        return self.layers * self.horizontal_samples

    def directions(self) -> np.ndarray:
        """Unit ray directions ``(rays, 3)`` in the robot frame, layer by layer.

        Layer k's columns are offset by k / layers of the column spacing, so the
        merged scan is ``layers`` times denser in azimuth, as on many real sensors.
        """
        az = np.linspace(-math.pi, math.pi, self.horizontal_samples, endpoint=False)
        el = np.linspace(self.elevation_min_rad, self.elevation_max_rad, self.layers)
        a, e = np.meshgrid(az, el)
        # stagger the layers' columns so that together they sample every 1/layers column
        a = a + (np.arange(self.layers)[:, None] / self.layers) * (2 * math.pi / len(az))
        return np.stack([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)],
                        axis=-1).reshape(-1, 3)


class MeshCaster(OwnClient):
    """PyBullet's batched ray test on the world as one static triangle mesh."""

    def __init__(self, world: World, threads: int = 1) -> None:
        super().__init__()
        self.threads = threads
        build_mesh_scene(self.client, world)

    def cast(self, origin: np.ndarray, dirs: np.ndarray, near_m: float, far_m: float
             ) -> np.ndarray:
        """Distance to each ray's first hit in ``[near_m, far_m]``, NaN for none."""
        hits = pb.rayTestBatch(origin + near_m * dirs, origin + far_m * dirs,
                               numThreads=self.threads, physicsClientId=self.client)
        fraction = np.fromiter((h[2] if h[0] >= 0 else np.nan for h in hits),
                               dtype=float, count=len(hits))
        return near_m + fraction * (far_m - near_m)


CASTERS = {"boxes": lambda world, threads: BoxCaster(world), "pybullet": MeshCaster}


class LidarModel:
    """Casts one sweep per call to :meth:`scan` from a given ground-truth pose."""

    def __init__(self, world: World, config: LidarConfig | None = None, seed: int = 0) -> None:
        self.config = config or LidarConfig()
        self._rng = stream(seed, "lidar")
        self._dirs = self.config.directions()
        self._mount = np.array([self.config.mount_x_m, 0.0, self.config.mount_z_m])
        self.caster = CASTERS[self.config.caster](world, self.config.threads)

    def scan(self, pose: Pose2D) -> np.ndarray:
        """Hit points ``(N, 3)`` float32 in the robot frame for the robot at ``pose``."""
        cfg = self.config
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        origin = np.array([pose.x, pose.y, 0.0]) + rot @ self._mount
        dist = self.caster.cast(origin, self._dirs @ rot.T, cfg.range_min_m, cfg.range_max_m)
        dist += cfg.noise_sigma_m * self._rng.standard_normal(len(dist))
        with np.errstate(invalid="ignore"):  # a lost ray's NaN compares False: not kept
            keep = (dist > cfg.range_min_m) & (dist < cfg.range_max_m)
            if cfg.dropout_prob > 0:
                keep &= self._rng.random(len(dist)) >= cfg.dropout_prob
            keep &= self._mount[2] + dist * self._dirs[:, 2] >= cfg.min_point_z_m
        rows = np.flatnonzero(keep)
        return (self._mount + dist[rows, None] * self._dirs[rows]).astype(np.float32)

    def close(self) -> None:
        self.caster.close()

    def __enter__(self) -> LidarModel:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
