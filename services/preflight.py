"""What ``zencomp up`` checks before it starts anything: a run that cannot work never begins.

Two stacks on one bus corrupt each other's trials (two simulators on the same keys),
so the router's endpoint must be free (or, with ``--no-router``, a router must
answer there); the viewer's port must be free; the world file and every setting
must be valid. Each problem is said once, with its fix.
"""

from __future__ import annotations

import socket

from shared.config import ConfigError
from shared.world_loader import load_world

ROUTER_TIMEOUT_MS = 2000


def tcp_address(endpoint: str) -> tuple[str, int] | None:
    """(host, port) of a ``tcp/HOST:PORT`` or ``udp/...`` endpoint; None for other links."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or proto not in ("tcp", "udp"):
        return None
    rest = rest.split("#", 1)[0]
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        raise ConfigError(f"endpoint {endpoint!r}: write tcp/HOST:PORT, e.g. tcp/127.0.0.1:7447")
    return host.strip("[]"), int(port)


def port_taken(host: str, port: int) -> str | None:
    """Why ``host:port`` cannot be listened on, or None if it can."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as servers do
        try:
            sock.bind((host, port))
        except OSError as exc:
            return exc.strerror or str(exc)
    return None


def router_answers(endpoint: str) -> str | None:
    """Why no router answers at ``endpoint``, or None if one does."""
    import zenoh

    from shared.bus import ZenohOptions
    options = ZenohOptions(mode="client", connect=(endpoint,))
    try:
        zenoh.open(options.to_config(connect_timeout_ms=ROUTER_TIMEOUT_MS)).close()
    except zenoh.ZError as exc:
        return str(exc).splitlines()[0]
    return None


def problems(config) -> list[str]:
    """Everything that would make ``config`` fail once started, each with its fix."""
    found = []
    try:
        load_world(config.world)
    except ConfigError as exc:
        found.append(str(exc))
    address = tcp_address(config.listen)
    if config.router and address is not None and (why := port_taken(*address)):
        found.append(f"the router endpoint {config.listen} is taken ({why}): is another "
                     "zencomp up running? Stop it, or give this one --zenoh-listen "
                     "tcp/127.0.0.1:PORT with a free port")
    if not config.router and (why := router_answers(config.listen)):
        found.append(f"--no-router, but no router answers at {config.listen} ({why}): start "
                     "one, or drop --no-router")
    if config.viewer and config.viewer_port and (why := port_taken(config.viewer_bind,
                                                                     config.viewer_port)):
        found.append(f"the viewer port {config.viewer_bind}:{config.viewer_port} is taken "
                     f"({why}): give --viewer-port another port, or --no-viewer")
    return found
