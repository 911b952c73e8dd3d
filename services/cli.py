"""The ``zencomp`` command line: up, keys, echo, teleop, trial, campaign, runner, health,
record, replay, info, foxglove."""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
from pathlib import Path

from services.registry import CONTROLLERS, TASKS
from shared.bus import SessionAbortedError, add_zenoh_args
from shared.config import ConfigError
from shared.keys import DEFAULT_ROBOT_ID, DEFAULT_ROUTER_ENDPOINT
from shared.schedule import TRIAL_DURATION_S
from shared.world_loader import DEFAULT_WORLD, available_worlds, resolve_world


def _parser() -> argparse.ArgumentParser:
    env = os.environ
    parser = argparse.ArgumentParser(prog="zencomp", description="Simulate, run and evaluate "
                                     "mobile-robot software as Zenoh services.")
    sub = parser.add_subparsers(dest="command", required=True)

    up = sub.add_parser("up", help="run the router and all services as local processes",
                        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    up.add_argument("--world", default=env.get("ZENCOMP_WORLD", DEFAULT_WORLD),
                    help=f"world name or .toml path ({', '.join(available_worlds())})")
    up.add_argument("--seed", type=int, default=int(env.get("ZENCOMP_SEED", "0")))
    up.add_argument("--speed", type=float, default=float(env.get("ZENCOMP_SPEED", "1")),
                    help="sim seconds per wall second, 0 = as fast as possible")
    up.add_argument("--duration", type=float, default=0.0,
                    help="stop after this many sim seconds (0: a trial's own length, then "
                         "stay up while the viewer runs; with no behaviour, until Ctrl-C)")
    up.add_argument("--start", default="default", help="start pose: default, random or x,y,yaw")
    up.add_argument("--robot", default=env.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID))
    up.add_argument("--zenoh-listen", default=DEFAULT_ROUTER_ENDPOINT,
                    help="endpoint of the router every service connects to")
    up.add_argument("--no-router", action="store_true",
                    help="do not start a router (one is already running at --zenoh-listen)")
    up.add_argument("--task", choices=TASKS.names(), default=None,
                    help="whose sensors run, and whose evaluator with --behaviour (default: "
                         "the task of the behaviour, e.g. doors for doors; else coverage)")
    up.add_argument("--behaviour", choices=[*CONTROLLERS.names(), "none"],
                    default=env.get("ZENCOMP_BEHAVIOUR", "sweep"),
                    help="the controller, run with the task's evaluator as a trial of "
                         f"--duration (default {TRIAL_DURATION_S:g} s); none: a bare robot to "
                         "drive by hand")
    up.add_argument("--controller", default="",
                    help="run this plug-in (FILE.py:ClassName) as the controller, live, "
                         "scored by the task's evaluator")
    up.add_argument("--controller-config", default="",
                    help="TOML file of the plug-in's settings")
    up.add_argument("--preset", default=env.get("ZENCOMP_PRESET"),
                    help="the controller's parameter preset (default: its own)")
    up.add_argument("--localiser", action="store_true",
                    help="also run the corner localiser (from the start pose; with --start "
                         "random it searches for the pose)")
    up.add_argument("--results", default=env.get("ZENCOMP_RESULTS", "results/live"),
                    help="where the evaluator's result files go")
    up.add_argument("--record", default="", metavar="FILE.mcap",
                    help="record robot/** into this MCAP file while the stack runs")
    up.add_argument("--restart", choices=["on-failure", "no"], default="on-failure",
                    help="restart a crashed service (backoff 0.5 s doubling to 8 s)")
    up.add_argument("--restart-limit", type=int, default=5,
                    help="crashes of one service within a minute before giving up")
    up.add_argument("--no-viewer", action="store_true",
                    help="do not serve the web view (without it, the run ends with its trial)")
    up.add_argument("--viewer-bind", default=env.get("ZENCOMP_VIEWER_BIND", "127.0.0.1"),
                    help="address the web view is served on")
    up.add_argument("--viewer-port", type=int,
                    default=int(env.get("ZENCOMP_VIEWER_PORT", "8080")))

    keys = sub.add_parser("keys", help="print the key table with fields and units")
    keys.add_argument("--markdown", action="store_true", help="Markdown, as in docs/keys.md")

    echo = sub.add_parser("echo", help="print decoded messages live, like ros2 topic echo")
    echo.add_argument("key", help="key expression, e.g. robot/r0/sim/pose or robot/r0/**")
    echo.add_argument("--count", type=int, default=0, help="stop after N messages (0 = never)")
    add_zenoh_args(echo)
    teleop = sub.add_parser("teleop", help="drive the robot from this terminal (W/A/S/D/Q/E)")
    teleop.add_argument("--robot", default=env.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID))
    add_zenoh_args(teleop)
    doctor = sub.add_parser("doctor", help="what is alive, how fast each key flows, drops; "
                            "exit 1 on a missing service or a slow key")
    doctor.add_argument("--robot", default=env.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID))
    doctor.add_argument("--listen-s", type=float, default=3.0, help="how long to listen")
    doctor.add_argument("--require", type=lambda v: [x for x in v.split(",") if x],
                        default=["sim"], help="services that must be alive (comma-separated)")
    add_zenoh_args(doctor)
    health = sub.add_parser("health", help="exit 0 if a service is up on the bus (for Docker)")
    health.add_argument("--service", default=env.get("ZENCOMP_SERVICE", ""),
                        help="service whose liveliness token must be visible (env "
                             "ZENCOMP_SERVICE; router or empty: the session alone)")
    health.add_argument("--timeout-s", type=float, default=3.0)
    add_zenoh_args(health)
    new = sub.add_parser("new", help="write a starter: zencomp new controller NAME")
    new.add_argument("what", choices=["controller"])
    new.add_argument("name", help="module name, e.g. wall_bouncer (class WallBouncer)")
    new.add_argument("--dir", default=".", help="folder to write NAME.py and test_NAME.py in")
    from services.record.commands import add_parsers as add_record_parsers
    from services.trials.commands import add_parsers
    add_parsers(sub)
    add_record_parsers(sub)
    foxglove = sub.add_parser("foxglove", add_help=False,
                              help="serve the robot live to Foxglove or Lichtblick on "
                                   "ws://127.0.0.1:8765 (--help for its flags)")
    foxglove.add_argument("args", nargs=argparse.REMAINDER)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["foxglove"]:  # its own parser: python -m services.foxglove
        from services.foxglove.__main__ import main as foxglove_main
        return foxglove_main(argv[1:])
    args = _parser().parse_args(argv)
    if args.command == "keys":
        from services.tools import print_keys
        print_keys(args.markdown)
        return 0
    if args.command == "echo":
        from services.tools import echo
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        try:
            return echo(args, stop)
        except SessionAbortedError:
            return 0
    if args.command == "teleop":
        from services.teleop import run as run_teleop
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        try:
            return run_teleop(args, stop)
        except SessionAbortedError:
            return 0
    if args.command in ("echo", "doctor", "teleop"):  # say so while waiting for the router
        logging.basicConfig(level=logging.WARNING, format="zencomp: %(message)s",
                            stream=sys.stderr)
    if args.command == "doctor":
        from services.doctor import diagnose
        try:
            return diagnose(args, sys.stdout)
        except SessionAbortedError:
            return 1
    if args.command == "new":
        from services.scaffold import class_name, new_controller
        try:
            written = new_controller(args.name, Path(args.dir))
        except ConfigError as exc:
            print(f"zencomp new: {exc}", file=sys.stderr)
            return 2
        for path in written:
            print(f"wrote {path}")
        print(f"score it: zencomp trial --controller {written[0]}:"
              f"{class_name(args.name)}; test it: python -m pytest "
              f"{written[1]}")
        return 0
    if args.command == "health":
        from services.health import check
        return check(args)
    if args.command in ("record", "replay", "info"):
        from services.record import commands as recording
        try:
            if args.command == "record":
                return recording.run_record(args, argv)
            return (recording.run_replay if args.command == "replay" else recording.run_info)(args)
        except ConfigError as exc:
            print(f"zencomp {args.command}: {exc}", file=sys.stderr)
            return 2
    if args.command in ("trial", "campaign", "runner"):
        from services.trials import commands
        run = {"trial": commands.run_trial_command, "campaign": commands.run_campaign_command,
               "runner": commands.run_runner_command}[args.command]
        try:
            return run(args)
        except ConfigError as exc:
            print(f"zencomp {args.command}: {exc}", file=sys.stderr)
            return 2
    from services import preflight
    from services.launcher import UpConfig, run_up
    from services.supervisor import RestartPolicy
    try:
        resolve_world(args.world)
        config = UpConfig(world=args.world, seed=args.seed, speed=args.speed,
                          duration_s=args.duration, robot=args.robot, listen=args.zenoh_listen,
                          router=not args.no_router, start=args.start, task=args.task,
                          localiser=args.localiser, results=args.results,
                          record=str(Path(args.record).resolve()) if args.record else "",
                          behaviour=None if args.behaviour == "none" else args.behaviour,
                          preset=args.preset, viewer=not args.no_viewer,
                          controller=args.controller,
                          restart=RestartPolicy(mode=args.restart,
                                                max_per_minute=args.restart_limit),
                          controller_config=str(Path(args.controller_config).resolve())
                          if args.controller_config else "",
                          viewer_bind=args.viewer_bind, viewer_port=args.viewer_port)
        found = preflight.problems(config)
    except ConfigError as exc:
        found = [str(exc)]
    for problem in found:
        print(f"zencomp up: {problem}", file=sys.stderr)
    if found:
        return 2
    return run_up(config)


if __name__ == "__main__":
    raise SystemExit(main())
