"""The one place that opens Zenoh sessions and moves messages on and off the bus.

Services call :func:`add_zenoh_args` and :func:`open_session`, then use
:class:`Bus` to publish dataclass messages and :class:`Inbox` to receive them.
Samples are decoded on Zenoh's callback thread and only valid messages are handed
to the service loop through a bounded queue (no Zenoh calls and no blocking in a
callback); malformed samples are counted and dropped, never raised into the loop.
"""

from __future__ import annotations

import argparse
import faulthandler
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import zenoh

from shared.bus.inbox import Inbox
from shared.config import ConfigError
from shared.keys import DEFAULT_ROUTER_ENDPOINT, Topic, alive_key
from shared.messages import Message

log = logging.getLogger(__name__)
MODES = ("client", "peer", "router")
PARENT_ENV = "ZENCOMP_PARENT_PID"  # set by zencomp up for its children
PARENT_POLL_S = 0.5
SIGNAL_POLL_S = 0.05  # how soon a waiter sees a stop a signal asked for


@dataclass(frozen=True)
class ZenohOptions:
    """How to join the bus: mode, endpoints and an optional Zenoh config file."""

    mode: str = "client"
    connect: tuple[str, ...] = (DEFAULT_ROUTER_ENDPOINT,)
    listen: tuple[str, ...] = ()
    config_file: Path | None = None
    multicast_scouting: bool = False

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"zenoh mode {self.mode!r} is not one of {', '.join(MODES)}")
        if self.config_file is not None and not Path(self.config_file).is_file():
            raise ConfigError(f"zenoh config file {self.config_file} does not exist")

    def to_config(self, connect_timeout_ms: int = 1000) -> zenoh.Config:
        """A Zenoh config: file (if any) first, then these options on top.

        The first connection attempt gives up after ``connect_timeout_ms`` so the
        caller can retry while still answering signals; once connected, lost links
        are retried by Zenoh itself, forever.
        """
        conf = (zenoh.Config.from_file(str(self.config_file)) if self.config_file
                else zenoh.Config())
        conf.insert_json5("mode", json.dumps(self.mode))
        conf.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
        if self.connect:
            conf.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        if self.listen:
            conf.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
        conf.insert_json5("connect/timeout_ms", str(connect_timeout_ms))
        conf.insert_json5("connect/exit_on_failure", "true")
        conf.insert_json5("connect/retry", json.dumps(
            {"period_init_ms": 250, "period_max_ms": 2000, "period_increase_factor": 2}))
        return conf


class SessionAbortedError(RuntimeError):
    """A stop was requested while still waiting for the first connection."""


def until_signalled(body, args) -> int:
    """Run a terminal command's ``body(args, stop)`` until Ctrl-C or SIGTERM sets ``stop``;
    a stop while still connecting ends it quietly (exit 0)."""
    logging.basicConfig(level=logging.WARNING, format="zencomp: %(message)s", stream=sys.stderr)
    stop = StopFlag().install()
    try:
        return body(args, stop)
    except SessionAbortedError:
        return 0


def _split(value: str | None) -> list[str]:
    return [v.strip() for v in (value or "").split(",") if v.strip()]


def add_zenoh_args(parser: argparse.ArgumentParser, default_mode: str = "client") -> None:
    """Add --mode/--connect/--listen/--zenoh-config, defaulting to ZENOH_* variables."""
    env = os.environ
    group = parser.add_argument_group("zenoh")
    group.add_argument("--mode", choices=MODES, default=env.get("ZENOH_MODE", default_mode),
                       help="zenoh session mode (env ZENOH_MODE; default %(default)s)")
    group.add_argument("--connect", action="append", default=None, metavar="ENDPOINT",
                       help="endpoint to connect to, repeatable (env ZENOH_CONNECT, comma "
                            f"separated; default {DEFAULT_ROUTER_ENDPOINT} in client mode)")
    group.add_argument("--listen", action="append", default=None, metavar="ENDPOINT",
                       help="endpoint to listen on, repeatable (env ZENOH_LISTEN)")
    group.add_argument("--zenoh-config", type=Path, default=env.get("ZENOH_CONFIG") or None,
                       metavar="FILE", help="zenoh JSON5 config file applied first "
                                            "(env ZENOH_CONFIG)")


def options_from_args(args: argparse.Namespace) -> ZenohOptions:
    """Turn parsed flags (see :func:`add_zenoh_args`) into :class:`ZenohOptions`."""
    env = os.environ
    connect = (parse_endpoints(args.connect) if args.connect is not None
               else _split(env.get("ZENOH_CONNECT")))
    listen = (parse_endpoints(args.listen) if args.listen is not None
              else _split(env.get("ZENOH_LISTEN")))
    if not connect and args.mode == "client" and not _file_connects(args.zenoh_config):
        connect = [DEFAULT_ROUTER_ENDPOINT]
    return ZenohOptions(mode=args.mode, connect=tuple(connect), listen=tuple(listen),
                        config_file=args.zenoh_config)


def _file_connects(path: Path | None) -> bool:
    """Whether a Zenoh config file names endpoints to connect to (a secured stack's role
    file names its router's socket): then no default endpoint is added."""
    if path is None or not Path(path).is_file():
        return False
    try:
        return bool(json.loads(zenoh.Config.from_file(str(path)).get_json("connect/endpoints")))
    except (zenoh.ZError, ValueError):
        return False


class _Stoppable(Protocol):
    def is_set(self) -> bool: ...


def open_session(options: ZenohOptions, stop: _Stoppable | None = None) -> zenoh.Session:
    """Open a session, retrying until the endpoints answer (start order never matters).

    Raises :class:`SessionAbortedError` if ``stop`` is set while waiting. Use the result
    as a context manager so it is closed on every path.
    """
    log.info("zenoh %s session, connect=%s listen=%s", options.mode,
             ",".join(options.connect) or "-", ",".join(options.listen) or "-")
    attempts = 0
    while True:
        try:
            return zenoh.open(options.to_config())
        except zenoh.ZError as exc:
            # only "no endpoint answered" is worth waiting for; a bad listen address is not
            if not options.connect or "unable to connect" not in str(exc).lower():
                raise
            attempts += 1
            if attempts == 1:
                log.warning("waiting for the router at %s ...", ",".join(options.connect))
            if stop is not None and stop.is_set():
                raise SessionAbortedError("stopped before connecting") from exc


class StopFlag:
    """Set by SIGINT or SIGTERM; loops poll it and then leave their ``with`` blocks.

    The signal handler only sets a plain attribute: a handler that took a lock (as
    ``threading.Event.set`` does) could wait for ever on one its own thread held when the
    signal came, in the middle of a ``wait``. Waiters see the request within
    ``SIGNAL_POLL_S``.
    """

    def __init__(self) -> None:
        self._event = threading.Event()
        self._signalled = False
        self._limit_s: float | None = None

    def install(self, shutdown_limit_s: float | None = None) -> StopFlag:
        """Route SIGINT and SIGTERM to this flag (main thread only); under ``zencomp up``,
        also set it when the launcher is gone, so no service outlives a killed launcher.

        With ``shutdown_limit_s``, a process still alive that long after the stop request
        (a close that never returns, say) writes every thread's stack to stderr and exits
        1. The timer is faulthandler's own thread, so it fires even while Python is stuck.
        """
        self._limit_s = shutdown_limit_s
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self._on_signal())
        parent = os.environ.get(PARENT_ENV, "")
        if parent.isdigit():
            threading.Thread(target=self._watch_parent, args=(int(parent),),
                             daemon=True).start()
        return self

    def _watch_parent(self, parent: int) -> None:
        while not self._event.wait(PARENT_POLL_S):
            if os.getppid() != parent:
                log.warning("the launcher (pid %d) is gone; stopping", parent)
                self.set()

    def _on_signal(self) -> None:
        if self._limit_s is not None and not self.is_set():
            faulthandler.dump_traceback_later(self._limit_s, exit=True)  # no Python lock
        self._signalled = True

    def set(self) -> None:
        if self._limit_s is not None and not self.is_set():
            faulthandler.dump_traceback_later(self._limit_s, exit=True)
        self._event.set()

    def is_set(self) -> bool:
        return self._signalled or self._event.is_set()

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to ``timeout_s``; True as soon as a stop was requested."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        while not self.is_set():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            self._event.wait(min(remaining, SIGNAL_POLL_S))
        return True




class Bus:
    """Typed publishing and subscribing for one robot over an open session.

    The bus numbers each key's messages itself (``seq`` 0, 1, 2, ...), so the
    parts that make messages never track sequence numbers.
    """

    def __init__(self, session: zenoh.Session, robot_id: str, prefix: str = "") -> None:
        self.session = session
        self.robot_id = robot_id
        self.prefix = prefix
        self.published = 0
        self._publishers: dict[str, zenoh.Publisher] = {}
        self._seq: dict[str, int] = {}

    def key(self, topic: Topic) -> str:
        return self.prefix + topic.key(self.robot_id)

    def publish(self, topic: Topic, msg: Message) -> None:
        """Put ``msg`` on the topic's key with the key's next ``seq``; types must match."""
        if not isinstance(msg, topic.message):
            raise TypeError(f"{topic.leaf} carries {topic.message.__name__}, "
                            f"not {type(msg).__name__}")
        key = self.key(topic)
        pub = self._publishers.get(key)
        if pub is None:
            pub = self._publishers[key] = self.session.declare_publisher(key)
        seq = self._seq.get(key, 0)
        self._seq[key] = seq + 1
        pub.put(msg.to_bytes(seq=seq))
        self.published += 1

    def inbox(self, topic: Topic, latest: bool = True,
              wake: threading.Event | None = None) -> Inbox:
        return Inbox(self.session, self.key(topic), topic.message, latest=latest, wake=wake)

    def declare_alive(self, service: str) -> zenoh.LivelinessToken:
        """Liveliness token ``zencomp/alive/<robot>/<service>``; gone when the session ends."""
        return self.session.liveliness().declare_token(
            self.prefix + alive_key(self.robot_id, service))


def parse_endpoints(values: Sequence[str]) -> tuple[str, ...]:
    """Flatten repeated and comma-separated endpoint flags."""
    return tuple(e for v in values for e in _split(v))
