"""Which ``Host`` and ``Origin`` headers the viewer answers: its defence against DNS rebinding.

A web page from any site can make the browser connect to 127.0.0.1 under the
site's own name (rebinding the name to this machine), and the browser then sends
matching ``Host`` and ``Origin`` headers. Comparing them proves nothing; naming an
allowed host does. Allowed are loopback names (``localhost``, ``*.localhost``),
loopback addresses, the bind address, any IP literal when bound to every
interface (an IP literal cannot be rebound), and the names given with
``--allowed-host`` (``*`` allows every name and turns the check off).
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass
from urllib.parse import urlsplit

WILDCARD_BINDS = ("0.0.0.0", "::", "")
PATH_MAX = 2048          # characters of a request's path
PATH_PART_MAX = 255      # characters of one of its parts (a file name's limit)


def request_problem(path: str, hosts: list[str], origins: list[str]) -> str | None:
    """Why a request is malformed (answered 400), or None: one Host, at most one Origin,
    and a path of printable characters whose parts a file system could hold."""
    if len(hosts) != 1:
        return f"{len(hosts)} Host headers"
    if len(origins) > 1:
        return f"{len(origins)} Origin headers"
    if len(path) > PATH_MAX or not path.isprintable():
        return "a path too long or with a control character"
    if any(len(part) > PATH_PART_MAX for part in path.split("?", 1)[0].split("/")):
        return f"a path part longer than {PATH_PART_MAX} characters"
    return None


def host_name(netloc: str) -> str | None:
    """The host of a ``host[:port]`` header value, lower-case, or None if it is not one."""
    if not netloc or any(c in netloc for c in "/\\@?# \t"):
        return None
    try:
        name = urlsplit(f"//{netloc}").hostname
    except ValueError:
        return None
    return name.rstrip(".") if name else None


def _ip(name: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        return ipaddress.ip_address(name)
    except ValueError:
        return None


@dataclass(frozen=True)
class HostGate:
    """The names this server answers to, from its bind address and the allowed names."""

    bind: str = "127.0.0.1"
    allowed: tuple[str, ...] = ()

    def allows_name(self, name: str | None) -> bool:
        if name is None:
            return False
        allowed = {a.lower().rstrip(".") for a in self.allowed}
        if "*" in allowed or name in allowed or name == self.bind.lower():
            return True
        if name == "localhost" or name.endswith(".localhost"):
            return True
        ip = _ip(name)
        if ip is None:
            return False
        return ip.is_loopback or self.bind in WILDCARD_BINDS

    def allows(self, host: str | None, origin: str | None) -> bool:
        """Whether a request with these headers came through a name the user reached us by."""
        if not self.allows_name(host_name(host or "")):
            return False
        if origin is None:  # not a browser, or a same-origin GET: the Host check decides
            return True
        try:
            parts = urlsplit(origin)
        except ValueError:
            return False
        return parts.scheme in ("http", "https") and self.allows_name(host_name(parts.netloc))
