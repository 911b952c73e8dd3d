"""``zencomp health``: is this container's service on the bus? (for Docker HEALTHCHECK)

Exit 0 when a Zenoh session to the configured endpoint opens within the timeout and,
for a named service, its liveliness token is visible; exit 1 otherwise.
"""

from __future__ import annotations

import argparse
import socket

import zenoh

from shared.bus import options_from_args
from shared.keys import alive_key, runner_alive_key


def token_key(service: str) -> str | None:
    """The liveliness key that shows ``service`` is up (None: the session is enough)."""
    if service in ("", "router", "campaign"):
        return None
    if service == "runner":
        return runner_alive_key(f"{socket.gethostname()}-$*")
    return alive_key("*", service)


def check(args: argparse.Namespace) -> int:
    options = options_from_args(args)
    try:
        session = zenoh.open(options.to_config(connect_timeout_ms=int(args.timeout_s * 1000)))
    except zenoh.ZError:
        return 1
    with session:
        key = token_key(args.service)
        if key is None:
            return 0
        replies = session.liveliness().get(key, timeout=args.timeout_s)
        return 0 if any(r.ok is not None for r in replies) else 1
