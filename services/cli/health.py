"""``zencomp health``: is this container's service on the bus? (for Docker HEALTHCHECK)

Exit 0 when a Zenoh session to the configured endpoint opens within the timeout and,
for a named service, its liveliness token is visible and its status arrives (every
service that reads the bus sends one a second); exit 1 otherwise, saying which. A token
alone is not enough: any client can declare one on an open bus, and a frozen service
keeps its token for a while. Nothing on the bus says which session sent a sample or holds
a token (a plain client can set a sample's source information to anything), so whether
token and status come from the same process cannot be checked here; under access control
only the service's own user may hold either.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading

import zenoh

from shared.bus import add_zenoh_args, options_from_args
from shared.bus.service import STATUS_PERIOD_S
from shared.keys import NO_STATUS_SERVICES, alive_key, any_robot_key, status_topic


def token_key(service: str) -> str | None:
    """The liveliness key that shows ``service`` is up (None: the session is enough).

    ``evaluator`` is the evaluator of $ZENCOMP_TASK, on the bus under its task's name.
    """
    if service in ("", "router", "campaign"):  # these hold no token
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
        service = key.rsplit("/", 1)[1]
        status = threading.Event()
        sub = None if service in NO_STATUS_SERVICES else session.declare_subscriber(
            any_robot_key(status_topic(service).leaf), lambda _: status.set())
        replies = session.liveliness().get(key, timeout=args.timeout_s)
        if not any(r.ok is not None for r in replies):
            sys.stderr.write(f"zencomp health: no {service} holds a liveliness token\n")
            return 1
        if sub is not None and not status.wait(2 * STATUS_PERIOD_S):  # one comes each second
            sys.stderr.write(f"zencomp health: {service} holds a token but sent no status "
                             f"in {2 * STATUS_PERIOD_S:g} s\n")
            return 1
        return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    health = sub.add_parser("health", help="exit 0 if a service is up on the bus (for Docker)")
    health.add_argument("--service", default=os.environ.get("ZENCOMP_SERVICE", ""),
                        help="service whose liveliness token must be visible (env "
                             "ZENCOMP_SERVICE; router or empty: the session alone)")
    health.add_argument("--timeout-s", type=float, default=3.0)
    add_zenoh_args(health)
    health.set_defaults(run=check)
