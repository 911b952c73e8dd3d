"""What every service shell shares: command line, logging, pacing, and ``serve``.

:func:`serve` runs any node (a sensor, controller or evaluator part, see
:mod:`shared.roles`) behind the bus: it opens the session, holds the service's
liveliness token, subscribes to the node's inputs, feeds it their messages in time
order, publishes what it returns, and reports its counters when it stops.
"""

from __future__ import annotations

import argparse
import heapq
import json
import logging
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from shared import messages as m
from shared.bus import (
    Bus,
    SessionAbortedError,
    StopFlag,
    add_zenoh_args,
    open_session,
    options_from_args,
)
from shared.config import CommandParser, ConfigError
from shared.faults import Faults
from shared.keys import CMD_TELEOP, DEFAULT_ROBOT_ID, status_topic
from shared.robot import Twist
from shared.roles.node import Node
from shared.world_loader import DEFAULT_WORLD

log = logging.getLogger(__name__)
IDLE_WAIT_S = 0.1  # longest wait for input before checking for a stop
STATUS_PERIOD_S = 1.0  # wall seconds between a service's status messages
# a service still alive this long after SIGTERM ends itself (stacks on stderr, exit 1):
# inside the 3 s both zencomp up and compose give before SIGKILL
SHUTDOWN_LIMIT_S = 2.0


def service_parser(prog: str, description: str, default_mode: str = "client"
                   ) -> argparse.ArgumentParser:
    """An argument parser with --robot, --log-level and the Zenoh flags."""
    parser = CommandParser(prog=prog, description=description.strip(),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot", default=os.environ.get("ZENCOMP_ROBOT", DEFAULT_ROBOT_ID),
                        help="robot id; keys live under robot/<id>/ (env ZENCOMP_ROBOT; "
                             "default %(default)s)")
    parser.add_argument("--log-level", default=os.environ.get("ZENCOMP_LOG_LEVEL", "INFO"),
                        choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="log level")
    add_zenoh_args(parser, default_mode)
    return parser


def add_service_command(sub: argparse._SubParsersAction, name: str, summary: str,
                        main: Callable[[list[str]], int]) -> None:
    """``zencomp <name>`` as the service itself: its flags are the service's own parser's
    (``--help`` lists them), handed on whole."""
    command = sub.add_parser(name, add_help=False, help=f"{summary} (--help for its flags)")
    command.add_argument("args", nargs=argparse.REMAINDER)
    command.set_defaults(run=lambda args: main(args.args))


def add_world_args(parser: argparse.ArgumentParser, seed_help: str) -> None:
    """--world and --seed, defaulting to ZENCOMP_WORLD and ZENCOMP_SEED."""
    env = os.environ
    parser.add_argument("--world", default=env.get("ZENCOMP_WORLD", DEFAULT_WORLD),
                        help="world name or .toml path (env ZENCOMP_WORLD; default "
                             "%(default)s)")
    parser.add_argument("--seed", type=int, default=int(env.get("ZENCOMP_SEED", "0")),
                        help=f"{seed_help} (env ZENCOMP_SEED; default %(default)s)")


def run_service(level: str, body: Callable[[StopFlag], None]) -> int:
    """Set up logging and signals, run ``body``; a :class:`ConfigError` exits 2 with its text.

    Any other exception is a bug: it propagates with its traceback (exit 1).
    """
    configure_logging(level)
    stop = StopFlag().install(SHUTDOWN_LIMIT_S)
    try:
        body(stop)
    except SessionAbortedError:
        log.info("stopped while waiting for the bus")
    except ConfigError as exc:
        log.error("%s", exc)
        return 2
    return 0


def configure_logging(level: str) -> None:
    """One-line log records on stderr; the launcher prefixes them with the service name."""
    logging.basicConfig(level=level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")


@contextmanager
def on_bus(service: str, args: argparse.Namespace, stop: StopFlag) -> Iterator[Bus]:
    """A bus for ``args.robot`` with the service's liveliness token, closed on every path."""
    with open_session(options_from_args(args), stop) as session:
        bus = Bus(session, args.robot)
        token = bus.declare_alive(service)
        try:
            yield bus
        finally:
            token.undeclare()


class Health:
    """A served node's ``<service>/status``, put on the bus once a second of wall time."""

    def __init__(self, node: Node, inboxes: list, faults: Faults) -> None:
        self.node, self.inboxes, self.faults = node, inboxes, faults
        self.start_s = self.last_s = time.monotonic()
        self.busy_s, self.sim_t = 0.0, 0.0

    def maybe_publish(self, bus: Bus) -> None:
        now = time.monotonic()
        if now - self.last_s < STATUS_PERIOD_S:
            return
        busy_pct = min(100.0, 100.0 * self.busy_s / (now - self.last_s))
        self.last_s, self.busy_s = now, 0.0
        ins = self.inboxes
        bus.publish(status_topic(self.node.name), m.ServiceStatus(
            t=self.sim_t, service=self.node.name, uptime_s=now - self.start_s,
            busy_pct=busy_pct, received=sum(i.received for _, i in ins),
            published=bus.published, malformed=sum(i.malformed for _, i in ins),
            dropped=sum(i.overflowed for _, i in ins), oversized=sum(i.oversized for _, i in ins),
            restarts=int(getattr(self.node, "restarts", 0)),
            inputs=json.dumps({topic.leaf: i.received for topic, i in ins}),
            errors=self.faults.errors + sum(i.errors for _, i in ins),
            foreign=int(getattr(self.node, "foreign", 0))))


class StatusBeat:
    """``<service>/status`` once a second for the loops that are not served nodes
    (the Foxglove bridge, the recorder): the same message, from their own counters."""

    def __init__(self, service: str) -> None:
        self.service = service
        self.start_s = self.last_s = time.monotonic()

    def maybe_publish(self, bus: Bus, *, received: int, malformed: int, errors: int,
                      oversized: int = 0, dropped: int = 0, sim_t: float = 0.0) -> None:
        now = time.monotonic()
        if now - self.last_s < STATUS_PERIOD_S:
            return
        self.last_s = now
        bus.publish(status_topic(self.service), m.ServiceStatus(
            t=sim_t, service=self.service, uptime_s=now - self.start_s, busy_pct=0.0,
            received=received, published=bus.published, malformed=malformed, dropped=dropped,
            oversized=oversized, restarts=0, inputs="{}", errors=errors))


@dataclass(frozen=True)
class ServeReport:
    """What a served node saw: messages in, dropped, malformed, failed, and messages out."""

    received: int
    malformed: int
    dropped: int
    published: int
    oversized: int = 0
    errors: int = 0


def serve(node: Node, args: argparse.Namespace, stop: StopFlag,
          passes: tuple[type[BaseException], ...] = ()) -> ServeReport:
    """Run ``node`` on the bus until ``stop`` is set or the node is done.

    Messages waiting at once are fed in time order across keys (ties in the node's input
    order), each key's in the order they arrived.
    An exception while the node handles one message costs that message only (see
    :mod:`shared.faults`), except the types in ``passes``, which end the service.
    """
    with on_bus(node.name, args, stop) as bus:
        wake = threading.Event()
        inboxes = [(topic, bus.inbox(topic, latest=node.latest_only, wake=wake))
                   for topic in node.inputs]
        rank = {topic: i for i, topic in enumerate(node.inputs)}
        log.info("%s on robot %s: takes %s", node.name, args.robot,
                 ", ".join(t.leaf for t in node.inputs))
        faults = Faults(node.name, passes=passes)
        health = Health(node, inboxes, faults)
        while not stop.is_set() and not node.done:
            wake.wait(IDLE_WAIT_S)
            wake.clear()
            t0 = time.monotonic()
            # merged by time, each key in its order of arrival (so a burst of stray times
            # is never sorted into a steady stream)
            streams = [[(topic, msg) for msg in inbox.drain()] for topic, inbox in inboxes]
            for topic, msg in heapq.merge(*streams, key=lambda tm: (tm[1].t, rank[tm[0]])):
                health.sim_t = max(health.sim_t, msg.t)
                with faults.guard("%s at t=%.3f", topic.leaf, msg.t):
                    for out_topic, out_msg in node.receive(topic, msg):
                        bus.publish(out_topic, out_msg)
                if node.done:
                    break
            health.busy_s += time.monotonic() - t0
            health.maybe_publish(bus)
        report = ServeReport(received=sum(i.received for _, i in inboxes),
                             malformed=sum(i.malformed for _, i in inboxes),
                             dropped=sum(i.overflowed for _, i in inboxes),
                             published=bus.published,
                             oversized=sum(i.oversized for _, i in inboxes),
                             errors=faults.errors + sum(i.errors for _, i in inboxes))
    log.info("%s stopping: %d messages in (%d malformed, %d dropped, %d oversized, %d failed),"
             " %d out", node.name, report.received, report.malformed, report.dropped,
             report.oversized, report.errors, report.published)
    if report.dropped:
        log.warning("%s fell behind its inputs: %d messages were dropped unseen", node.name,
                    report.dropped)
    return report


class Pacer:
    """Holds a loop to ``speed`` sim seconds per wall second (0 = no waiting)."""

    def __init__(self, speed: float, max_lag_s: float = 0.5) -> None:
        if speed < 0:
            raise ConfigError(f"speed must be >= 0, got {speed}")
        self.speed = speed
        self.max_lag_s = max_lag_s
        self._origin: tuple[float, float] | None = None  # (wall, sim) at the anchor
        self.resyncs = 0

    def wait(self, sim_t: float, stop: StopFlag) -> None:
        """Sleep until wall time catches up with ``sim_t``; re-anchor (and say so) if far behind."""
        if self.speed == 0:
            return
        now = time.monotonic()
        if self._origin is None:
            self._origin = (now, sim_t)
            return
        wall0, sim0 = self._origin
        due = wall0 + (sim_t - sim0) / self.speed
        if now - due > self.max_lag_s:
            self.resyncs += 1
            log.warning("running %.2f s behind real time at speed %g; re-anchoring pacing "
                        "(%d times so far)", now - due, self.speed, self.resyncs)
            self._origin = (now, sim_t)
            return
        stop.wait(due - now)


def drive(bus: Bus, twist: Twist | None, t: float = 0.0) -> None:
    """Put a remote driver's command (from a :class:`~shared.teleop_gate.TeleopGate`) on
    ``cmd/teleop``; None: nothing to send."""
    if twist is not None:
        bus.publish(CMD_TELEOP, m.VelocityCommand(t=t, vx=twist.vx, vy=twist.vy, wz=twist.wz))
