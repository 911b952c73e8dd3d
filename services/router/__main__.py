"""Zenoh router: the hub every zencomp service connects to (replaces RoboComp's rcnode).

Always in router mode, whatever ZENOH_MODE says.

Listens on tcp/127.0.0.1:7447 by default; pass --listen tcp/0.0.0.0:7447 to serve
other hosts (then secure it, see the README).
"""

from __future__ import annotations

import logging
import os

import zenoh

from shared.bus import StopFlag, open_session, options_from_args
from shared.bus.service import SHUTDOWN_LIMIT_S, configure_logging, service_parser
from shared.keys import DEFAULT_ROUTER_ENDPOINT

log = logging.getLogger("zencomp.router")


def main(argv: list[str] | None = None) -> int:
    parser = service_parser("python -m services.router", __doc__.splitlines()[0],
                            default_mode="router")
    args = parser.parse_args(argv)
    args.mode = "router"  # whatever ZENOH_MODE says for the other services
    configure_logging(args.log_level)
    if args.listen is None and not os.environ.get("ZENOH_LISTEN"):
        args.listen = [DEFAULT_ROUTER_ENDPOINT]
    if args.connect is None and not os.environ.get("ZENOH_CONNECT"):
        args.connect = []
    stop = StopFlag().install(SHUTDOWN_LIMIT_S)
    try:
        options = options_from_args(args)
    except ValueError as exc:
        log.error("%s", exc)
        return 2
    try:
        session = open_session(options)
    except zenoh.ZError as exc:
        log.error("cannot start the router on %s: %s", ", ".join(options.listen), exc)
        return 2
    with session:
        log.info("router %s listening on %s", session.zid(), ", ".join(options.listen))
        while not stop.wait(1.0):
            pass
    log.info("router stopped")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
