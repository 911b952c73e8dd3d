"""WallBouncer: a zencomp controller plug-in.

Score it:   zencomp trial --task coverage --world box1 --controller wall_bouncer.py:WallBouncer
Compare:    zencomp campaign --task coverage --worlds box1,box2 --trials 5 \\
                --controllers sweep:paper,wall_bouncer.py:WallBouncer
Run it live: zencomp up --controller wall_bouncer.py:WallBouncer
"""

import math

import numpy as np

from shared.roles.plugin import Command, Observation


class WallBouncer:
    """Drive forward; turn on the spot while something is close ahead."""

    # the sources this controller reads; the first one paces it (once per 0.1 s of sim
    # time). Choose among "lidar", "odom", "camera" and "localiser" (the last two only
    # in tasks that have them: doors, localise-*).
    needs = ("lidar", "odom")

    def __init__(self, config: dict, rng: np.random.Generator) -> None:
        # config: the TOML file given with --controller-config, as a dict (may be empty)
        # rng: a seeded generator; draw every random number from it, so that the same
        # seed gives the same trial, bit for bit
        self.speed_mps = float(config.get("speed_mps", 0.5))
        self.clear_m = float(config.get("clear_m", 0.7))
        self.rng = rng

    def step(self, obs: Observation) -> Command:
        # obs.t           sim time, s
        # obs.points      LiDAR hits, filtered: (n, 3) x y z in m, robot frame
        #                 (x forward, y left, z up from the floor)
        # obs.raw_points  the same, unfiltered
        # obs.odom        wheel odometry: .x .y .yaw .vx .vy .wz (drifts), or None
        # obs.image()     the camera panorama as BGR pixels (camera tasks), or None
        # obs.localiser   the localiser's estimate: .x .y .yaw .valid (localise tasks)
        pts = obs.points
        ahead = pts[(pts[:, 0] > 0) & (np.abs(pts[:, 1]) < 0.3)] if len(pts) else pts
        nearest = float(np.min(np.hypot(ahead[:, 0], ahead[:, 1]))) if len(ahead) else math.inf
        if nearest < self.clear_m:
            return Command(0.0, 0.0, 1.0, state="TURN")  # rad/s, counter-clockwise
        return Command(self.speed_mps, 0.0, 0.0, state="FORWARD")  # m/s forward
