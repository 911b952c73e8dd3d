"""LiDAR service: casts a 3D scan from the latest ground-truth pose at a sim-time rate.

Subscribes: robot/<id>/sim/pose (Pose, latest only)
Publishes:  robot/<id>/lidar/scan (LidarScan), stamped with the pose's sim time
"""

from __future__ import annotations

import argparse
import logging
import math

from services.lidar.model import LidarConfig, LidarModel
from shared import keys
from shared import messages as m
from shared.bus import Bus, StopFlag, open_session, options_from_args
from shared.geometry import Pose2D
from shared.service import add_world_args, run_service, service_parser
from shared.world import load_world

log = logging.getLogger("zencomp.lidar")


class ScanSchedule:
    """Decides which poses get a scan: the first pose at or after each 1/rate_hz slot."""

    def __init__(self, rate_hz: float) -> None:
        self.period_s = 1.0 / rate_hz
        self.next_t: float | None = None

    def due(self, t: float) -> bool:
        if self.next_t is not None and t < self.next_t - 1.5 * self.period_s:
            self.next_t = None  # sim time went backwards: the sim restarted
        if self.next_t is not None and t < self.next_t - 1e-9:
            return False
        self.next_t = (math.floor(t / self.period_s + 1e-9) + 1) * self.period_s
        return True


def run(args: argparse.Namespace, config: LidarConfig, stop: StopFlag) -> None:
    world = load_world(args.world)
    schedule = ScanSchedule(config.rate_hz)
    with open_session(options_from_args(args), stop) as session:
        bus = Bus(session, args.robot)
        token = bus.declare_alive("lidar")
        poses = bus.inbox(keys.POSE)
        with LidarModel(world, config, seed=args.seed) as model:
            log.info("world %s: %d layers x %d rays at %g Hz, range %.1f m", world.name,
                     config.layers, config.horizontal_samples, config.rate_hz,
                     config.range_max_m)
            while not stop.is_set():
                pose = poses.recv(timeout_s=0.1)
                if pose is None or not schedule.due(pose.t):
                    continue
                points = model.scan(Pose2D(pose.x, pose.y, pose.yaw))
                bus.publish(keys.SCAN, m.LidarScan(
                    t=pose.t, seq=bus.next_seq(keys.SCAN), n=len(points), points=points,
                    layers=config.layers, range_max=config.range_max_m))
        log.info("stopping; %d malformed poses dropped", poses.malformed)
        token.undeclare()


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.lidar", __doc__.splitlines()[0])
    d = LidarConfig()
    add_world_args(parser, "seed for range noise and dropout")
    parser.add_argument("--rate-hz", type=float, default=d.rate_hz, help="scans per sim second")
    parser.add_argument("--layers", type=int, default=d.layers, help="vertical layers")
    parser.add_argument("--horizontal-samples", type=int, default=d.horizontal_samples,
                        help="rays per layer over 360 degrees")
    parser.add_argument("--elevation-min-rad", type=float, default=d.elevation_min_rad)
    parser.add_argument("--elevation-max-rad", type=float, default=d.elevation_max_rad)
    parser.add_argument("--mount-x-m", type=float, default=d.mount_x_m,
                        help="sensor position ahead of the base frame")
    parser.add_argument("--mount-z-m", type=float, default=d.mount_z_m,
                        help="sensor height above the floor")
    parser.add_argument("--range-min-m", type=float, default=d.range_min_m)
    parser.add_argument("--range-max-m", type=float, default=d.range_max_m)
    parser.add_argument("--noise-sigma-m", type=float, default=d.noise_sigma_m,
                        help="Gaussian range noise, 1 sigma")
    parser.add_argument("--dropout-prob", type=float, default=d.dropout_prob,
                        help="probability that a hit is lost")
    parser.add_argument("--threads", type=int, default=d.threads,
                        help="ray-casting threads (0 = all cores)")
    args = parser.parse_args(argv)

    def body(stop: StopFlag) -> None:
        config = LidarConfig(
            rate_hz=args.rate_hz, layers=args.layers, horizontal_samples=args.horizontal_samples,
            elevation_min_rad=args.elevation_min_rad, elevation_max_rad=args.elevation_max_rad,
            mount_x_m=args.mount_x_m, mount_z_m=args.mount_z_m, range_min_m=args.range_min_m,
            range_max_m=args.range_max_m, noise_sigma_m=args.noise_sigma_m,
            dropout_prob=args.dropout_prob, threads=args.threads)
        run(args, config, stop)

    return run_service(args.log_level, body)


if __name__ == "__main__":
    raise SystemExit(main())
