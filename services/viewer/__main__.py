"""``python -m services.viewer``: a live web view of the robot, with teleoperation.

Serves one page at http://127.0.0.1:8080/ (``--bind``, ``--port``): the world,
the robot and its trail, LiDAR points, coverage, localiser and controller views,
the camera, and the services on the bus. Keys W/S, A/D, Q/E (Shift: fast), a
gamepad and the STOP button drive the robot through ``cmd/teleop`` and
``cmd/estop``.
"""

from __future__ import annotations

import argparse
import asyncio
import os

from services.viewer.feed import FeedConfig, ViewFeed
from services.viewer.hosts import HostGate
from services.viewer.page_teleop import PageTeleop, PageTeleopConfig
from services.viewer.server import Listen, Viewer
from shared.bus import StopFlag
from shared.bus.service import add_world_args, on_bus, run_service, service_parser
from shared.config import ConfigError, add_config_flags, config_from_flags
from shared.world_loader import load_world


def _split(text: str | None) -> list[str]:
    return [part.strip() for part in (text or "").split(",") if part.strip()]


def run(args: argparse.Namespace, stop: StopFlag) -> None:
    env = os.environ
    world = load_world(args.world)
    feed = ViewFeed(world, config_from_flags(args, FeedConfig))
    teleop = PageTeleop(config_from_flags(args, PageTeleopConfig))
    if not 0 <= args.port < 65536:
        raise ConfigError(f"--port {args.port}: use 0 (any free port) to 65535")
    with on_bus("viewer", args, stop) as bus:
        try:
            hosts = HostGate(args.bind, tuple(args.allowed_host or
                                              _split(env.get("ZENCOMP_ALLOWED_HOSTS"))))
            asyncio.run(Viewer(bus, feed, teleop, hosts).run(Listen(args.bind, args.port), stop))
        except OSError as exc:
            raise ConfigError(f"cannot serve on {args.bind}:{args.port}: {exc.strerror}; "
                              "pick another --port or --bind") from exc


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.viewer", __doc__)
    add_world_args(parser, "unused (the world is drawn as loaded)")
    env = os.environ
    parser.add_argument("--bind", default=env.get("ZENCOMP_VIEWER_BIND", "127.0.0.1"),
                        help="address to serve on (env ZENCOMP_VIEWER_BIND; default "
                             "%(default)s: this machine only)")
    parser.add_argument("--port", type=int, default=env.get("ZENCOMP_VIEWER_PORT", "8080"),
                        help="port (env ZENCOMP_VIEWER_PORT; default %(default)s; 0: any free)")
    parser.add_argument("--allowed-host", action="append", metavar="NAME",
                        help="a host name the page may be reached by besides loopback names, "
                             "IP addresses and the bind address, repeatable; requests naming "
                             "any other host get 403 (a DNS-rebinding defence); * allows all "
                             "(env ZENCOMP_ALLOWED_HOSTS, comma separated)")
    add_config_flags(parser, FeedConfig)
    add_config_flags(parser, PageTeleopConfig)
    args = parser.parse_args(argv)
    return run_service(args.log_level, lambda stop: run(args, stop))


if __name__ == "__main__":
    raise SystemExit(main())
