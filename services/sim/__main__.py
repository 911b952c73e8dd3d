"""Simulator service: PyBullet physics of the OmniRobot in a world, over Zenoh.

Subscribes: robot/<id>/cmd/teleop, robot/<id>/cmd/auto (VelocityCommand, in order)
Watches:    liveliness of the command publishers (zencomp/alive/<id>/controller, .../teleop):
            when one dies, its source is dropped at once instead of after the timeout
Publishes:  robot/<id>/sim/clock, sim/pose, sim/contact, odom (at t = 0 and every tick)
"""

from __future__ import annotations

import argparse
import logging
import os
import secrets
import time
from collections import deque

import zenoh

from services.sim.simulator import SimConfig, Simulator
from services.sim.wire import CommandIntake, state_messages
from shared import keys
from shared.bus import StopFlag
from shared.bus.service import (
    Health,
    Pacer,
    add_world_args,
    on_bus,
    run_service,
    service_parser,
)
from shared.config import ConfigError, add_config_flags, config_from_flags
from shared.faults import Faults
from shared.geometry import Pose2D
from shared.seeding import stream
from shared.world import World
from shared.world_loader import load_world

log = logging.getLogger("zencomp.sim")
SOURCE_OF_SERVICE = {"controller": "auto", "teleop": "teleop", "joystick": "teleop",
                     "viewer": "teleop"}


class DepartureWatch:
    """Queues the names of command publishers whose liveliness token went away."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self._gone: deque[str] = deque()
        self._sub = session.liveliness().declare_subscriber(keys.alive_key(robot, "*"),
                                                            self._on_token)

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind == zenoh.SampleKind.DELETE:
            self._gone.append(str(sample.key_expr).rsplit("/", 1)[-1])

    def sources_gone(self) -> list[str]:
        gone = []
        while self._gone:
            source = SOURCE_OF_SERVICE.get(self._gone.popleft())
            if source:
                gone.append(source)
        return gone

    def close(self) -> None:
        self._sub.undeclare()


def start_pose(world: World, spec: str, seed: int) -> Pose2D:
    """``default`` (the world's pose), ``random`` (seeded) or ``x,y,yaw``."""
    if spec == "default":
        return world.start.pose
    if spec == "random":
        return world.sample_start(stream(seed, "start"))
    try:
        x, y, yaw = (float(v) for v in spec.split(","))
    except ValueError as exc:
        raise ConfigError(f"--start {spec!r}: use default, random or x,y,yaw") from exc
    return Pose2D.from_xyt((x, y, yaw))


def run(args: argparse.Namespace, stop: StopFlag) -> None:
    """Join the bus, build the simulation and tick it until stopped or done."""
    world = load_world(args.world)
    config = config_from_flags(args, SimConfig)
    start = start_pose(world, args.start, args.seed)
    with on_bus("sim", args, stop) as bus, \
            Simulator(world, config, seed=args.seed, start=start, gui=args.gui) as sim:
        intake = CommandIntake(sim)
        inboxes = [(topic, bus.inbox(topic, latest=False)) for topic in intake.inputs]
        departures = DepartureWatch(bus.session, args.robot)
        run_id = secrets.token_hex(6)  # an identity, not a draw: it never shapes the run
        log.info("world %s, seed %d, start (%.2f, %.2f, %.2f), speed %g, run %s", world.name,
                 args.seed, start.x, start.y, start.yaw, args.speed, run_id)
        pacer, state = Pacer(args.speed), sim.observe()
        faults = Faults("sim")
        health = Health(intake, inboxes, faults)
        while True:
            for topic, msg in state_messages(state, args.speed, run=run_id, world=world.name):
                bus.publish(topic, msg)
            if stop.is_set() or (args.duration and state.t >= args.duration - 1e-9):
                break
            pacer.wait(state.t, stop)
            for source in departures.sources_gone():
                log.warning("the %s command publisher left; braking", source)
                sim.forget_source(source)
            t0 = time.monotonic()
            for topic, inbox in inboxes:
                for msg in inbox.drain():  # in order: the newest valid one wins
                    with faults.guard("%s at t=%.3f", topic.leaf, msg.t):
                        intake.receive(topic, msg)
            state = sim.tick()
            health.busy_s += time.monotonic() - t0
            health.sim_t = state.t
            health.maybe_publish(bus)
        departures.close()
        dropped = sum(inbox.malformed for _, inbox in inboxes)
        log.info("stopping at t=%.2f s; dropped %d malformed and %d stale commands",
                 sim.t, dropped, intake.stale)
        if args.duration and state.t >= args.duration - 1e-9:
            log.info("reached %.1f s of sim time", state.t)


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.sim", __doc__)
    env = os.environ
    add_world_args(parser, "seed for odometry noise and random starts")
    parser.add_argument("--start", default=env.get("ZENCOMP_START", "default"),
                        help="start pose: default, random or x,y,yaw (env ZENCOMP_START)")
    parser.add_argument("--speed", type=float, default=env.get("ZENCOMP_SPEED", "1"),
                        help="sim seconds per wall second, 0 = as fast as possible")
    parser.add_argument("--duration", type=float, default=0.0,
                        help="stop after this many sim seconds (0 = run until stopped)")
    parser.add_argument("--gui", action="store_true", help="open the PyBullet window")
    add_config_flags(parser, SimConfig)
    args = parser.parse_args(argv)
    return run_service(args.log_level, lambda stop: run(args, stop))


if __name__ == "__main__":
    raise SystemExit(main())
