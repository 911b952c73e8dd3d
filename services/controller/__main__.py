"""Controller service: the sweeping FSM, run on every LiDAR scan.

Subscribes: robot/<id>/lidar/scan (LidarScan, latest only)
Publishes:  robot/<id>/cmd/auto (VelocityCommand), robot/<id>/controller/state
"""

from __future__ import annotations

import argparse
import logging
import os

from services.controller.sweep import PRESETS, SweepController
from shared import keys
from shared import messages as m
from shared.bus import Bus, StopFlag, open_session, options_from_args
from shared.seeding import stream
from shared.service import run_service, service_parser

log = logging.getLogger("zencomp.controller")
BEHAVIOURS = ("sweep",)


def run(args: argparse.Namespace, stop: StopFlag) -> None:
    controller = SweepController(PRESETS[args.preset], stream(args.seed, "controller"))
    with open_session(options_from_args(args), stop) as session:
        bus = Bus(session, args.robot)
        token = bus.declare_alive("controller")
        scans = bus.inbox(keys.SCAN)
        log.info("behaviour %s, preset %s, seed %d", args.behaviour, args.preset, args.seed)
        while not stop.is_set():
            scan = scans.recv(timeout_s=0.1)
            if scan is None:
                continue
            d = controller.step(scan.points)
            bus.publish(keys.CMD_AUTO, m.VelocityCommand(
                t=scan.t, seq=bus.next_seq(keys.CMD_AUTO), vx=d.vx, vy=d.vy, wz=d.wz))
            bus.publish(keys.CONTROLLER_STATE, m.ControllerState(
                t=scan.t, seq=bus.next_seq(keys.CONTROLLER_STATE), state=d.state, vx=d.vx,
                vy=d.vy, wz=d.wz))
        log.info("stopping in state %s; %d malformed scans dropped", controller.state,
                 scans.malformed)
        token.undeclare()


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.controller", __doc__.splitlines()[0])
    env = os.environ
    parser.add_argument("--behaviour", choices=BEHAVIOURS,
                        default=env.get("ZENCOMP_BEHAVIOUR", "sweep"),
                        help="controller behaviour (env ZENCOMP_BEHAVIOUR)")
    parser.add_argument("--preset", choices=sorted(PRESETS),
                        default=env.get("ZENCOMP_PRESET", "paper"),
                        help="parameter set: the paper's values or the final code's "
                             "(env ZENCOMP_PRESET)")
    parser.add_argument("--seed", type=int, default=int(env.get("ZENCOMP_SEED", "0")),
                        help="seed for the random turn choices (env ZENCOMP_SEED)")
    args = parser.parse_args(argv)
    return run_service(args.log_level, lambda stop: run(args, stop))


if __name__ == "__main__":
    raise SystemExit(main())
