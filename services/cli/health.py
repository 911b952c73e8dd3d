"""``zencomp health``: is this container's service on the bus? (for Docker HEALTHCHECK)

Exit 0 when a Zenoh session to the configured endpoint opens within the timeout and,
for a named service, its liveliness token is visible; exit 1 otherwise.
"""

from __future__ import annotations

import argparse
import os

import zenoh

from shared.bus import add_zenoh_args, options_from_args
from shared.keys import alive_key


def token_key(service: str) -> str | None:
    """The liveliness key that shows ``service`` is up (None: the session is enough).

    ``evaluator`` is the evaluator of $ZENCOMP_TASK, on the bus under its task's name.
    """
    if service in ("", "router", "campaign", "joystick", "foxglove"):  # these hold no token
        return None
    if service == "evaluator":
        from services.core.registry import TASKS
        service = TASKS.get(TASKS.check(os.environ.get("ZENCOMP_TASK", "coverage"))).service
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


def add_parsers(sub: argparse._SubParsersAction) -> None:
    health = sub.add_parser("health", help="exit 0 if a service is up on the bus (for Docker)")
    health.add_argument("--service", default=os.environ.get("ZENCOMP_SERVICE", ""),
                        help="service whose liveliness token must be visible (env "
                             "ZENCOMP_SERVICE; router or empty: the session alone)")
    health.add_argument("--timeout-s", type=float, default=3.0)
    add_zenoh_args(health)
    health.set_defaults(run=check)
