"""``python -m services.foxglove`` (``zencomp foxglove``): the robot live in Foxglove.

Serves the Foxglove WebSocket protocol on ws://127.0.0.1:8765 (``--bind``, ``--port``);
in Foxglove or Lichtblick, open a connection to that address.
"""

from __future__ import annotations

import argparse

from services.foxglove.bridge import serve_bridge
from shared.bus import StopFlag
from shared.bus.service import (
    add_service_command,
    add_world_args,
    on_bus,
    run_service,
    service_parser,
)
from shared.config import ConfigError, add_config_flags, config_from_flags
from shared.foxglove_view import FoxgloveConfig, FoxgloveView
from shared.world_loader import load_world


def run(args: argparse.Namespace, stop: StopFlag) -> None:
    if not 0 <= args.port < 65536:
        raise ConfigError(f"--port {args.port}: use 0 (any free port) to 65535")
    view = FoxgloveView(load_world(args.world), config_from_flags(args, FoxgloveConfig))
    with on_bus("foxglove", args, stop) as bus:
        try:
            serve_bridge(bus, view, args.bind, args.port, stop)
        except RuntimeError as exc:  # the SDK's error when the port is taken
            raise ConfigError(f"cannot serve on {args.bind}:{args.port}: {exc}; pick another "
                              "--port or --bind") from exc


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.foxglove", __doc__)
    add_world_args(parser, "unused (the world is drawn as loaded)")
    parser.add_argument("--bind", default="127.0.0.1",
                        help="address to serve on (default %(default)s: this machine only)")
    parser.add_argument("--port", type=int, default=8765, help="port (0: any free)")
    add_config_flags(parser, FoxgloveConfig)
    args = parser.parse_args(argv)
    return run_service(args.log_level, lambda stop: run(args, stop))


def add_parsers(sub: argparse._SubParsersAction) -> None:
    add_service_command(sub, "foxglove", "serve the robot live to Foxglove or Lichtblick on "
                        "ws://127.0.0.1:8765", main)


if __name__ == "__main__":
    raise SystemExit(main())
