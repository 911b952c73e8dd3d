"""``zencomp up``: its flags, checked before anything starts, then the launcher."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from services.core.registry import CONTROLLERS, TASKS
from services.up import preflight
from services.up.launcher import UpConfig, run_up
from services.up.supervisor import RestartPolicy
from shared.config import ConfigError, DefaultsHelpFormatter
from shared.keys import DEFAULT_ROBOT_ID, DEFAULT_ROUTER_ENDPOINT
from shared.schedule import TRIAL_DURATION_S
from shared.world_loader import DEFAULT_WORLD, available_worlds, resolve_world


def add_parsers(sub: argparse._SubParsersAction) -> None:
    env = os.environ
    up = sub.add_parser("up", help="run the router and all services as local processes",
                        formatter_class=DefaultsHelpFormatter)
    up.add_argument("--world", default=env.get("ZENCOMP_WORLD", DEFAULT_WORLD),
                    help=f"world name or .toml path ({', '.join(available_worlds())})")
    up.add_argument("--seed", type=int, default=env.get("ZENCOMP_SEED", "0"))
    up.add_argument("--speed", type=float, default=env.get("ZENCOMP_SPEED", "1"),
                    help="sim seconds per wall second, 0 = as fast as possible")
    up.add_argument("--duration", type=float, default=0.0,
                    help="stop after this many sim seconds (0: a trial's own length, then "
                         "stay up while the viewer runs; with no behaviour, until Ctrl-C)")
    up.add_argument("--start", default="default", help="start pose: default, random or x,y,yaw")
    up.add_argument("--robot", default=env.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID))
    up.add_argument("--zenoh-listen", default=DEFAULT_ROUTER_ENDPOINT,
                    help="endpoint of the router every service connects to")
    up.add_argument("--no-router", action="store_true",
                    help="do not start a router (one is already running at --zenoh-listen; "
                         "the stack then runs on that bus as it is, without logins)")
    up.add_argument("--open", action="store_true",
                    help="one router without logins, where any client may put any key (by "
                         "default anyone may watch and drive, but only the stack's own "
                         "services, logged in, may speak for the simulator and the rest)")
    up.add_argument("--task", choices=TASKS.names(), default=None,
                    help="whose sensors run, and whose evaluator with --behaviour (default: "
                         "the task of the behaviour, e.g. doors for doors; else coverage)")
    up.add_argument("--behaviour", choices=[*CONTROLLERS.names(), "none"],
                    default=env.get("ZENCOMP_BEHAVIOUR") or None,
                    help="the controller (default: the task's, sweep for coverage), run with "
                         f"the task's evaluator as a trial of --duration (default "
                         f"{TRIAL_DURATION_S:g} s); none: a bare robot to drive by hand")
    up.add_argument("--controller", default="",
                    help="run this plug-in (FILE.py:ClassName) as the controller, live, "
                         "scored by the task's evaluator")
    up.add_argument("--controller-config", default="",
                    help="TOML file of the plug-in's settings")
    up.add_argument("--preset", default=env.get("ZENCOMP_PRESET") or None,
                    help="the controller's parameter preset (default: its own)")
    up.add_argument("--localiser", action="store_true",
                    help="also run the LiDAR localiser (from the start pose; with --start "
                         "random it searches for the pose)")
    up.add_argument("--results", default=env.get("ZENCOMP_RESULTS", "results/live"),
                    help="where the evaluator's result files go")
    up.add_argument("--record", default="", metavar="FILE.mcap",
                    help="record robot/** into this MCAP file while the stack runs")
    up.add_argument("--ros2", action="store_true",
                    help="also run the ROS 2 bridge: the robot on rmw_zenoh's keys "
                         "(docs/ros2.md; needs the ros2 extra)")
    up.add_argument("--ros-domain", type=int, default=env.get("ROS_DOMAIN_ID", "0"),
                    help="the bridge's ROS 2 domain id (env ROS_DOMAIN_ID)")
    up.add_argument("--ros-namespace", default=env.get("ZENCOMP_ROS_NAMESPACE", "/"),
                    help="the bridge's ROS 2 namespace, e.g. /robot1")
    up.add_argument("--restart", choices=["on-failure", "no"], default="on-failure",
                    help="restart a crashed service (backoff 0.5 s doubling to 8 s)")
    up.add_argument("--restart-limit", type=int, default=5,
                    help="crashes of one service within a minute before giving up")
    up.add_argument("--no-viewer", action="store_true",
                    help="do not serve the web view (without it, the run ends with its trial)")
    up.add_argument("--viewer-bind", default=env.get("ZENCOMP_VIEWER_BIND", "127.0.0.1"),
                    help="address the web view is served on")
    up.add_argument("--viewer-port", type=int,
                    default=env.get("ZENCOMP_VIEWER_PORT", "8080"))
    up.set_defaults(run=run)


def config_from_args(args: argparse.Namespace) -> UpConfig:
    """The launcher's config from the flags; a :class:`ConfigError` names a bad one."""
    resolve_world(args.world)
    return UpConfig(world=args.world, seed=args.seed, speed=args.speed,
                    duration_s=args.duration, robot=args.robot, listen=args.zenoh_listen,
                    router=not args.no_router, start=args.start, task=args.task,
                    localiser=args.localiser, results=args.results,
                    record=str(Path(args.record).resolve()) if args.record else "",
                    behaviour=None if args.behaviour == "none" else (
                        args.behaviour or TASKS.get(args.task or "coverage").controller),
                    preset=args.preset, viewer=not args.no_viewer,
                    controller=args.controller,
                    restart=RestartPolicy(mode=args.restart, max_per_minute=args.restart_limit),
                    controller_config=str(Path(args.controller_config).resolve())
                    if args.controller_config else "",
                    viewer_bind=args.viewer_bind, viewer_port=args.viewer_port,
                    ros2=args.ros2, ros_domain=args.ros_domain, open_bus=args.open,
                    ros_namespace=args.ros_namespace)


def run(args: argparse.Namespace) -> int:
    try:
        config = config_from_args(args)
        found = preflight.problems(config)
    except ConfigError as exc:
        found = [str(exc)]
    for problem in found:
        print(f"zencomp up: {problem}", file=sys.stderr)
    if found:
        return 2
    return run_up(config)
