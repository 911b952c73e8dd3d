"""Gymnasium environments on the lock-step harness: ``zencomp/Coverage-v0``, ``zencomp/Doors-v0``.

Each step is one control period (0.1 s) of an :class:`~services.trials.episode.Episode`:
the same simulator, LiDAR, odometry, estimators and evaluator as ``zencomp trial``.

* Observation (a ``Dict``): ``ranges``, the LiDAR's filtered hits as a range image in
  the robot frame, ``lidar_bins`` equal sectors counter-clockwise from straight
  behind (-pi), each the nearest hit's horizontal range in metres, clipped to the
  sensor's maximum (``RANGE_MAX_M``, also where a sector saw nothing); ``velocity``, the
  odometry's (vx m/s, vy m/s, wz rad/s). Optionally ``pose``, the localiser's
  estimate (x, y, yaw; world frame), and for doors ``camera``, the panorama (RGB).
* Action: a ``Box(-1, 1, (3,))``, times the base's limits
  (``BaseLimits``: forward and sideways speed, turn rate).
* Reward: coverage, the floor newly swept in the step (m²) less ``contact_penalty``
  per new contact (the rewards of a trial without contacts sum to its swept area);
  doors, 1 per milestone of A -> B -> A passed, less ``contact_penalty`` per contact.
* ``terminated``: doors, the sequence done or a contact (the trial's end); coverage
  never. ``truncated``: the trial's time is up. ``info``: the evaluator's running
  figures. ``render_mode="rgb_array"``: the map the campaigns draw.

``reset(seed=s)`` draws the start (and, for ``world="gen"``, the generated world
``gen:s``) from the seed's streams: same seed, same actions, same observations.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import cv2
import gymnasium as gym
import numpy as np
from gymnasium import spaces

from services.core.registry import SENSORS, TASKS
from services.sim.omni_base import BaseLimits
from services.trials.episode import Episode
from services.trials.spec import TrialSpec
from shared import keys
from shared.roles.plugin import Observation
from shared.schedule import TRIAL_DURATION_S
from shared.world_gen import PREFIXES

RANGE_MAX_M = SENSORS.get("lidar").config().range_max_m  # the LiDAR's farthest range
SEED_HIGH = 2**31 - 1  # a reset without a seed draws the trial's from [0, SEED_HIGH)


def range_image(points: np.ndarray, bins: int) -> np.ndarray:
    """Nearest horizontal range per sector (``bins`` from -pi, counter-clockwise)."""
    out = np.full(bins, RANGE_MAX_M, np.float32)
    if len(points):
        angle = np.arctan2(points[:, 1], points[:, 0])
        sector = np.minimum(((angle + np.pi) / (2 * np.pi) * bins).astype(int), bins - 1)
        np.minimum.at(out, sector, np.hypot(points[:, 0], points[:, 1]).astype(np.float32))
    return np.minimum(out, RANGE_MAX_M)


class ZencompEnv(gym.Env):
    """One task's trials as a Gymnasium environment (see the module doc)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    task = "coverage"

    def __init__(self, world: str = "box1", duration_s: float | None = None,
                 lidar_bins: int = 90, with_pose: bool = False, with_camera: bool = False,
                 contact_penalty: float = 1.0, engine: str = "fast",
                 render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: None or 'rgb_array'")
        if lidar_bins < 4:
            raise ValueError("lidar_bins must be at least 4")
        self.world, self.lidar_bins, self.engine = world, lidar_bins, engine
        self.duration_s = duration_s or self._default_duration()
        self.contact_penalty, self.render_mode = contact_penalty, render_mode
        self.needs = (keys.SCAN, keys.ODOM, *((keys.LOCALISER_POSE,) if with_pose else ()),
                      *((keys.CAMERA_IMAGE,) if with_camera else ()))
        limits = BaseLimits()
        self.scale = np.array([limits.max_linear_mps, limits.max_linear_mps,
                               limits.max_angular_radps])
        obs = {"ranges": spaces.Box(0.0, RANGE_MAX_M, (lidar_bins,), np.float32),
               "velocity": spaces.Box(-10.0, 10.0, (3,), np.float32)}
        if with_pose:
            obs["pose"] = spaces.Box(-1e6, 1e6, (3,), np.float32)
        if with_camera:
            obs["camera"] = spaces.Box(0, 255, self._camera_shape(), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.episode: Episode | None = None
        self._last: dict = {}

    def _default_duration(self) -> float:
        return TRIAL_DURATION_S

    def _camera_shape(self) -> tuple[int, int, int]:
        cfg = SENSORS.get("camera").config()
        return (cfg.height_px, cfg.width_px, 3)

    def _spec(self, seed: int) -> TrialSpec:
        # world="gen" or "gen-doors": a new generated room for each seed
        world = f"{self.world}:{seed}" if self.world in PREFIXES else self.world
        return TrialSpec(world=world, seed=seed, duration_s=self.duration_s, task=self.task,
                         engine=self.engine)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is None:  # Gymnasium's own generator picks the trial's seed
            seed = int(self.np_random.integers(0, SEED_HIGH))
        self.close()
        self.episode = Episode(replace(self._spec(seed), index=None), self.needs)
        self.episode.advance()
        self._last = self.episode.evaluator.progress()
        return self._observation(), self._info()

    def step(self, action):
        if self.episode is None:
            raise RuntimeError("call reset() before step()")
        act = np.asarray(action, dtype=float).reshape(3)
        if not np.isfinite(act).all():  # refused before the trial sees it: nothing moves
            raise ValueError(f"action {act.tolist()} is not finite")
        act = np.clip(act, -1.0, 1.0) * self.scale
        self.episode.command(float(act[0]), float(act[1]), float(act[2]))
        running = self.episode.advance()
        now = self.episode.evaluator.progress()
        reward = self._reward(self._last, now)
        self._last = now
        terminated = self._terminated(now)
        truncated = not running and not terminated
        return self._observation(), float(reward), terminated, truncated, self._info()

    def _reward(self, before: dict, now: dict) -> float:
        gain = now["swept_m2"] - (before["swept_m2"] if before.get("elapsed_s") else 0.0)
        return gain - self.contact_penalty * (now["contacts"] - before["contacts"])

    def _terminated(self, now: dict) -> bool:
        return False

    def _observation(self) -> dict:
        latest = self.episode.latest
        obs = Observation(self.episode.t, latest)
        odom = obs.odom
        out = {"ranges": range_image(obs.points[:, :2], self.lidar_bins),
               "velocity": np.array([odom.vx, odom.vy, odom.wz] if odom else [0.0] * 3,
                                    np.float32)}
        if keys.LOCALISER_POSE in self.needs:
            est = obs.localiser
            out["pose"] = np.array([est.x, est.y, est.yaw] if est else [0.0] * 3, np.float32)
        if keys.CAMERA_IMAGE in self.needs:
            image = obs.image()
            out["camera"] = (cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if image is not None
                             else np.zeros(self.observation_space["camera"].shape, np.uint8))
        return out

    def _info(self) -> dict[str, Any]:
        return {**self._last, "t": self.episode.t, "world": self.episode.spec.world}

    def render(self):
        if self.render_mode != "rgb_array" or self.episode is None:
            return None
        png = self.episode.evaluator.artefacts(self.episode.spec.world).get(".png")
        if png is None:
            return None
        bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def close(self) -> None:
        if self.episode is not None:
            self.episode.close()
            self.episode = None


class CoverageEnv(ZencompEnv):
    """``zencomp/Coverage-v0``: sweep the floor (Activity 1)."""

    task = "coverage"


class DoorsEnv(ZencompEnv):
    """``zencomp/Doors-v0``: room A -> B -> A through the door (Activity 3)."""

    task = "doors"

    def __init__(self, world: str = "two_rooms", **kwargs) -> None:
        super().__init__(world=world, **kwargs)

    def _default_duration(self) -> float:
        return TASKS.get("doors").duration_s

    def _reward(self, before: dict, now: dict) -> float:
        return (now["milestones"] - before["milestones"]
                - self.contact_penalty * (now["contacts"] - before["contacts"]))

    def _terminated(self, now: dict) -> bool:
        return bool(now["success"] or now["contacts"])
