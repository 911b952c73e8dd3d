"""``python -m services.ros2`` (``zencomp ros2``): the robot as a ROS 2 node on rmw_zenoh.

Publishes /odom, /tf, /tf_static, /scan, /points, /ground_truth/pose, /localiser/pose,
/camera/image/compressed, /map and /clock, and takes /cmd_vel (Twist or TwistStamped) as
teleop, on rmw_zenoh's keys, so ROS 2 tools see the robot with nothing but
``RMW_IMPLEMENTATION=rmw_zenoh_cpp``. See docs/ros2.md.
"""

from __future__ import annotations

import argparse
import contextlib
import os

from services.core.registry import SENSORS
from shared.bus import StopFlag, ZenohOptions, open_session
from shared.bus.service import (
    add_service_command,
    add_world_args,
    on_bus,
    run_service,
    service_parser,
)
from shared.config import ConfigError, add_config_flags, config_from_flags
from shared.world_loader import load_world

# the bridge and its messages need the ros2 extra (rosbags, xxhash): imported when it runs,
# so every other zencomp command works without it


def mounts():
    """The built-in LiDAR's and camera's mounts and layers, from their configs."""
    from shared.ros2.topics import mounts_from

    return mounts_from(SENSORS.get("lidar").config(), SENSORS.get("camera").config())


def run(args: argparse.Namespace, stop: StopFlag) -> None:
    from services.ros2.bridge import RosSide, serve_ros2
    from shared.ros2.names import check_domain, check_namespace, check_node_name, node_name_for
    from shared.ros2.topics import BridgeConfig, Translator, static_messages

    side = RosSide(check_domain(args.domain), check_namespace(args.namespace),
                   check_node_name(args.node) if args.node else node_name_for(args.robot))
    config, parts = config_from_flags(args, BridgeConfig), mounts()
    static = static_messages(load_world(args.world), config, parts)
    with on_bus("ros2", args, stop) as bus, contextlib.ExitStack() as more:
        ros = bus.session
        if args.ros_connect:  # a ROS 2 router of its own (rmw_zenohd)
            ros = more.enter_context(open_session(ZenohOptions(
                mode="client", connect=tuple(args.ros_connect)), stop))
        serve_ros2(bus, ros, side, Translator(config, parts), static, stop)


def add_ros2_args(parser: argparse.ArgumentParser) -> None:
    try:
        from shared.ros2.topics import BridgeConfig
    except ModuleNotFoundError as exc:
        raise ConfigError(f"zencomp ros2 needs the ros2 extra ({exc.name} is missing): "
                          "pip install -e '.[ros2]'") from exc
    env = os.environ
    parser.add_argument("--domain", type=int, default=int(env.get("ROS_DOMAIN_ID", "0")),
                        help="ROS 2 domain id (env ROS_DOMAIN_ID; default %(default)s)")
    parser.add_argument("--namespace", default=env.get("ZENCOMP_ROS_NAMESPACE", "/"),
                        help="ROS 2 namespace of the node and its topics, e.g. /robot1 "
                             "(env ZENCOMP_ROS_NAMESPACE; default %(default)s)")
    parser.add_argument("--node", default="",
                        help="ROS 2 node name (default zencomp_<robot>)")
    parser.add_argument("--ros-connect", action="append", default=[], metavar="ENDPOINT",
                        help="a ROS 2 router (rmw_zenohd) to appear on, if not the stack's "
                             "own, e.g. tcp/127.0.0.1:7447 (repeatable)")
    add_config_flags(parser, BridgeConfig)


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.ros2", __doc__)
    add_world_args(parser, "unused")
    try:
        add_ros2_args(parser)
    except ConfigError as exc:
        parser.exit(2, f"{exc}\n")
    args = parser.parse_args(argv)
    return run_service(args.log_level, lambda stop: run(args, stop))


def add_parsers(sub: argparse._SubParsersAction) -> None:
    add_service_command(sub, "ros2", "the robot as a ROS 2 node on rmw_zenoh's keys "
                        "(docs/ros2.md)", main)


if __name__ == "__main__":
    raise SystemExit(main())
