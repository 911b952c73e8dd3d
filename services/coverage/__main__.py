"""Coverage service (the original "Aspirator"): scores a trial from ground truth.

Subscribes: robot/<id>/sim/pose (all poses, in order), robot/<id>/sim/contact
Publishes:  robot/<id>/coverage/stats (CoverageStats, 1 Hz of sim time)
Writes:     <out>/<name>.json and <out>/<name>.png when the trial ends (or on stop)
"""

from __future__ import annotations

import argparse
import logging
import os
import time
from pathlib import Path

from services.coverage.evaluator import CoverageConfig, CoverageEvaluator
from services.coverage.render import render_map, write_png_atomic
from services.coverage.wire import stats_message
from services.sim.robot import RobotConfig
from shared import keys
from shared.bus import Bus, StopFlag, open_session, options_from_args
from shared.geometry import Pose2D
from shared.results import write_json_atomic
from shared.service import add_world_args, run_service, service_parser
from shared.world import load_world

log = logging.getLogger("zencomp.coverage")


def run(args: argparse.Namespace, stop: StopFlag) -> None:
    world = load_world(args.world)
    config = CoverageConfig(duration_s=args.duration)
    with open_session(options_from_args(args), stop) as session:
        bus = Bus(session, args.robot)
        token = bus.declare_alive("coverage")
        poses = bus.inbox(keys.POSE, latest=False)
        contacts = bus.inbox(keys.CONTACT, latest=False)
        ev: CoverageEvaluator | None = None
        next_stats_t = 0.0
        wall0 = time.monotonic()
        while not stop.is_set() and not (ev and ev.done):
            pose = poses.recv(timeout_s=0.1)
            if pose is None:
                continue
            if ev is None:  # the trial starts at the first pose received
                ev = CoverageEvaluator(world, Pose2D(pose.x, pose.y, pose.yaw), config,
                                       RobotConfig())
                next_stats_t = pose.t
                log.info("trial started at t=%.2f s; best achievable tiles %.1f %%", pose.t,
                         ev.best_tiles_pct)
            ev.add_contacts(sum(1 for _ in contacts.drain()))
            ev.update(pose.t, Pose2D(pose.x, pose.y, pose.yaw))
            if pose.t >= next_stats_t - 1e-9 or ev.done:
                bus.publish(keys.COVERAGE_STATS, stats_message(ev, pose.t,
                                                               bus.next_seq(keys.COVERAGE_STATS)))
                next_stats_t += 1.0
        token.undeclare()
    if ev is not None:
        save(ev, args, time.monotonic() - wall0)


def save(ev: CoverageEvaluator, args: argparse.Namespace, wall_s: float) -> None:
    """Write the JSON result and the PNG map atomically."""
    out = Path(args.out)
    result = {"world": args.world, "robot": args.robot, "complete": ev.done,
              "start": list(ev.start.to_xyt()), **ev.result(), "wall_s": round(wall_s, 3)}
    write_json_atomic(out / f"{args.name}.json", result)
    title = f"{args.world}  tiles {ev.tiles_pct:.1f}%  swept {ev.swept_pct:.1f}%"
    write_png_atomic(out / f"{args.name}.png", render_map(ev, title))
    log.info("result: tiles %.1f %%, swept %.1f %% after %.1f s -> %s", ev.tiles_pct,
             ev.swept_pct, ev.elapsed_s, out / f"{args.name}.json")


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.coverage", __doc__.splitlines()[0])
    add_world_args(parser, "unused; accepted for a uniform command line")
    parser.add_argument("--duration", type=float,
                        default=float(os.environ.get("ZENCOMP_DURATION", "180")),
                        help="trial length in sim seconds (env ZENCOMP_DURATION)")
    parser.add_argument("--out", default=os.environ.get("ZENCOMP_RESULTS", "results/live"),
                        help="folder for the JSON and PNG (env ZENCOMP_RESULTS)")
    parser.add_argument("--name", default="coverage", help="file name of the result")
    args = parser.parse_args(argv)
    return run_service(args.log_level, lambda stop: run(args, stop))


if __name__ == "__main__":
    raise SystemExit(main())
