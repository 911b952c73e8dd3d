"""What ``zencomp up`` checks before it starts anything: a run that cannot work never begins.

Two stacks on one bus corrupt each other's trials (two simulators on the same keys),
so the router's endpoint must be free (or, with ``--no-router``, a router must
answer there and simulate no robot of this id); the viewer's port must be free; the
results folder must take a file; the world file and every setting must be valid. Each
problem is said once, with its fix.
"""

from __future__ import annotations

import importlib.util
import socket
import tempfile
from pathlib import Path

from shared.config import ConfigError
from shared.ros2.names import check_domain, check_namespace
from shared.world_loader import load_world

ROUTER_TIMEOUT_MS = 2000
SIM_QUERY_S = 1.0  # how long a running simulator's liveliness token is asked for


def endpoint_address(endpoint: str) -> tuple[str, str, int] | None:
    """(protocol, host, port) of a ``tcp/HOST:PORT`` or ``udp/HOST:PORT`` endpoint; None
    for other links."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or proto not in ("tcp", "udp"):
        return None
    rest = rest.split("#", 1)[0]
    host, sep, port = rest.rpartition(":")
    if not sep or not port.isdigit():
        raise ConfigError(f"endpoint {endpoint!r}: write {proto}/HOST:PORT, e.g. "
                          f"{proto}/127.0.0.1:7447")
    return proto, host.strip("[]"), int(port)


def port_taken(host: str, port: int, proto: str = "tcp") -> str | None:
    """Why ``host:port`` cannot be listened on with ``proto`` (tcp or udp), or None if
    it can."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    kind = socket.SOCK_DGRAM if proto == "udp" else socket.SOCK_STREAM
    with socket.socket(family, kind) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as servers do
        try:
            sock.bind((host, port))
        except OSError as exc:
            return exc.strerror or str(exc)
    return None


def bus_problem(endpoint: str, robot: str) -> str | None:
    """Why a stack for ``robot`` cannot join the router at ``endpoint``: none answers, or
    a simulator of that robot id is already on it. None if it can."""
    import zenoh

    from shared.bus import ZenohOptions
    from shared.keys import alive_key
    options = ZenohOptions(mode="client", connect=(endpoint,))
    try:
        session = zenoh.open(options.to_config(connect_timeout_ms=ROUTER_TIMEOUT_MS))
    except zenoh.ZError as exc:
        return f"no router answers at {endpoint} ({str(exc).splitlines()[0]}): start one, " \
            "or drop --no-router"
    try:
        replies = session.liveliness().get(alive_key(robot, "sim"), timeout=SIM_QUERY_S)
        if any(r.ok is not None for r in replies):
            return f"robot {robot!r} is already simulated on the bus at {endpoint}: give " \
                "this stack another --robot, or its own router (drop --no-router)"
    finally:
        session.close()
    return None


def unwritable(folder: Path) -> str | None:
    """Why results cannot be written into ``folder`` (made if missing), or None."""
    for part in [folder, *folder.parents]:
        if part.exists() and not part.is_dir():
            return f"{part} is a file, not a folder"
        if part.exists():
            break
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".zencomp-probe-"):
            pass
    except OSError as exc:
        return exc.strerror or str(exc)
    return None


def problems(config) -> list[str]:
    """Everything that would make ``config`` fail once started, each with its fix."""
    found = []
    try:
        load_world(config.world)
    except ConfigError as exc:
        found.append(str(exc))
    address = endpoint_address(config.listen)
    if config.router and address is not None and (why := port_taken(*address[1:], address[0])):
        found.append(f"the router endpoint {config.listen} is taken ({why}): is another "
                     "zencomp up running? Stop it, or give this one --zenoh-listen "
                     "tcp/127.0.0.1:PORT with a free port")
    if not config.router and (why := bus_problem(config.listen, config.robot)):
        found.append(f"--no-router, but {why}")
    if (why := unwritable(Path(config.results))) is not None:
        found.append(f"the results folder {config.results} cannot be written ({why}): give "
                     "--results a folder this user can write")
    if config.viewer and config.viewer_port and (why := port_taken(config.viewer_bind,
                                                                     config.viewer_port)):
        found.append(f"the viewer port {config.viewer_bind}:{config.viewer_port} is taken "
                     f"({why}): give --viewer-port another port, or --no-viewer")
    if config.ros2:
        found += ros2_problems(config)
    return found


def ros2_problems(config) -> list[str]:
    """Why the ROS 2 bridge could not start: the extra missing or a bad domain or namespace."""
    found = [] if importlib.util.find_spec("rosbags") and importlib.util.find_spec("xxhash") \
        else ["--ros2 needs the ros2 extra (rosbags, xxhash): pip install -e '.[ros2]'"]
    for check, value in ((check_domain, config.ros_domain),
                         (check_namespace, config.ros_namespace)):
        try:
            check(value)
        except ConfigError as exc:
            found.append(f"--ros2: {exc}")
    return found
