"""The viewer's shell: bus samples into the feed, frames out to pages over WebSocket.

One asyncio loop serves the page's static files and the WebSocket on one port.
Zenoh callbacks only queue raw samples; the loop decodes them at display rate.
Each page has its own sender that always sends the newest frame and skips the
ones it was too slow for, so a page that never reads holds up nobody but itself.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import mimetypes
import time
from collections import deque
from dataclasses import dataclass
from http import HTTPStatus
from pathlib import Path

import zenoh
from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from services.viewer.feed import ViewFeed
from services.viewer.hosts import HostGate, request_problem
from services.viewer.page_teleop import Command, Estop, PageTeleop
from shared import keys
from shared import messages as m
from shared.bus import Bus, StopFlag
from shared.faults import Faults
from shared.log_limit import LogLimit, ThrottledLogs
from shared.terminal import shown
from shared.wire import MAX_PAYLOAD_BYTES

log = logging.getLogger("zencomp.viewer")
STATIC = Path(__file__).with_name("static")
QUEUE_MAX = 8192  # samples waiting for the loop; beyond it the oldest are dropped and counted


@dataclass(frozen=True)
class Listen:
    """Where the page is served."""

    bind: str = "127.0.0.1"
    port: int = 8080


class SampleQueue:
    """What the Zenoh callbacks hand to the loop: raw samples and liveliness changes."""

    def __init__(self, session: zenoh.Session, robot: str) -> None:
        self.samples: deque[tuple[str, bytes, float]] = deque(maxlen=QUEUE_MAX)
        self.presence: deque[tuple[str, bool]] = deque()
        self.dropped = 0
        self.oversized = 0  # payloads over MAX_PAYLOAD_BYTES, dropped unread
        # every key of the table but the clock: a subscriber makes its publisher send, and
        # nothing else listens to the clock (sim time comes with every other message)
        self._subs = [session.declare_subscriber(topic.key(robot), self._on_sample)
                      for topic in keys.TOPICS if topic is not keys.CLOCK]
        self._subs.append(session.liveliness().declare_subscriber(
            keys.alive_key(robot, "*"), self._on_token, history=True))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if len(sample.payload) > MAX_PAYLOAD_BYTES:  # dropped unread, as every service does
            self.oversized += 1
            return
        if len(self.samples) == QUEUE_MAX:
            self.dropped += 1
        self.samples.append((str(sample.key_expr), sample.payload.to_bytes(), time.monotonic()))

    def _on_token(self, sample: zenoh.Sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        self.presence.append((name, sample.kind != zenoh.SampleKind.DELETE))

    def drain_into(self, feed: ViewFeed, faults: Faults) -> None:
        while self.presence:
            feed.service(*self.presence.popleft())
        while self.samples:
            key, payload, arrived_s = self.samples.popleft()
            with faults.guard("a sample on %s", key):
                feed.take(key, payload, arrived_s)

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()


def _static_response(path: str) -> Response:
    name = "index.html" if path in ("/", "/index.html") else path.lstrip("/")
    try:
        file = (STATIC / name).resolve()
        found = STATIC.resolve() in file.parents and file.is_file()
    except (OSError, ValueError):  # a name no file system holds: not found, never a 500
        found = False
    if not found:
        body, ctype, status = b"not found\n", "text/plain; charset=utf-8", HTTPStatus.NOT_FOUND
    else:
        body, status = file.read_bytes(), HTTPStatus.OK
        ctype = mimetypes.guess_type(file.name)[0] or "application/octet-stream"
        ctype += "; charset=utf-8" if ctype.startswith("text/") else ""
    headers = Headers([("Content-Type", ctype), ("Content-Length", str(len(body))),
                       ("Cache-Control", "no-cache"), ("Connection", "close")])
    return Response(status.value, status.phrase, headers, body)


class Viewer:
    """The feed, the pages and the teleop gate, on one asyncio loop."""

    def __init__(self, bus: Bus, feed: ViewFeed, teleop: PageTeleop,
                 hosts: HostGate | None = None) -> None:
        self.bus, self.feed, self.teleop = bus, feed, teleop
        self.hosts = hosts or HostGate()
        self.refused = 0
        self._refusal_log = LogLimit()
        self.faults = Faults("viewer")
        self.queue = SampleQueue(bus.session, bus.robot_id)
        self.frame_text = ""
        self.frame_no = 0
        self.new_frame = asyncio.Event()
        self.pages = 0
        self.frames_sent = 0
        self._ids = itertools.count(1)
        self.start_s = self.status_s = time.monotonic()

    def process_request(self, connection: ServerConnection, request: Request) -> Response | None:
        with self.faults.guard("a request for %.80r", request.path):
            return self._answer(connection, request)
        return self._refuse(connection, HTTPStatus.INTERNAL_SERVER_ERROR, "an error of ours")

    def _answer(self, connection: ServerConnection, request: Request) -> Response | None:
        headers = request.headers
        hosts, origins = headers.get_all("Host"), headers.get_all("Origin")
        if (why := request_problem(request.path, hosts, origins)) is not None:
            return self._refuse(connection, HTTPStatus.BAD_REQUEST, why)
        if not self.hosts.allows(hosts[0], origins[0] if origins else None):
            # a page of another site (or a name rebound to this machine) may not drive the robot
            return self._refuse(connection, HTTPStatus.FORBIDDEN,
                                f"host {shown(hosts[0])[:80]!r} from origin "
                                f"{shown(origins[0])[:80] if origins else None!r} (add "
                                "--allowed-host NAME to serve a name of your own)")
        upgrade = "upgrade" in ",".join(headers.get_all("Connection")).lower()
        if request.path != "/ws" or not upgrade:
            return _static_response(request.path.split("?", 1)[0])
        return None

    def _refuse(self, connection: ServerConnection, status: HTTPStatus, why: str) -> Response:
        """A 4xx answer, counted, and said at most once per interval."""
        self.refused += 1
        if self._refusal_log.ready():
            log.warning("refused a request (%d %s): %s (%d refused so far)", status.value,
                        status.phrase, why, self.refused)
        return connection.respond(status, f"{status.phrase.lower()}\n")

    def _apply(self, out: Command | Estop | None) -> None:
        t = self.feed.sim_t
        if isinstance(out, Command):
            self.bus.publish(keys.CMD_TELEOP, m.VelocityCommand(
                t=t, vx=out.twist.vx, vy=out.twist.vy, wz=out.twist.wz))
        elif isinstance(out, Estop):
            self.bus.publish(keys.CMD_ESTOP, m.EmergencyStop(t=t, engaged=int(out.engaged)))

    async def _send_frames(self, ws: ServerConnection) -> None:
        trail_sent, camera_sent, sent_no = 0, 0, 0
        while True:
            while self.frame_no == sent_no:
                self.new_frame.clear()
                await self.new_frame.wait()
            sent_no = self.frame_no
            await ws.send(self.frame_text)
            extra: dict = {"type": "extra"}
            trail = self.feed.trail_since(trail_sent)
            if trail:
                extra["trail_from"], extra["trail"] = trail_sent, trail
                trail_sent += len(trail)
            if self.feed.camera_seq != camera_sent:
                extra["camera"] = self.feed.camera()
                camera_sent = self.feed.camera_seq
            if len(extra) > 1:
                await ws.send(json.dumps(extra))
            self.frames_sent += 1

    async def handler(self, ws: ServerConnection) -> None:
        page = next(self._ids)
        self.pages += 1
        sender = None
        try:
            hello = {**self.feed.hello(), "limits": self.teleop.limits(), "page": page}
            await ws.send(json.dumps(hello))  # before any frame: the page resets on hello
            sender = asyncio.create_task(self._send_frames(ws))
            async for text in ws:
                with self.faults.guard("a message of page %d", page):
                    self._apply(self.teleop.handle(page, text, time.monotonic()))
        except ConnectionClosed:
            pass
        finally:
            self._apply(self.teleop.disconnect(page))
            if sender is not None:
                sender.cancel()
            self.pages -= 1

    def _build_frame(self) -> None:
        self.queue.drain_into(self.feed, self.faults)
        now = time.monotonic()
        self._apply(self.teleop.tick(now))
        frame = self.feed.frame(now)
        frame["viewer"] = {"pages": self.pages, "dropped": self.queue.dropped,
                           "page_malformed": self.teleop.malformed,
                           "unknown_keys": self.feed.unknown}
        self.frame_text = json.dumps(frame)
        self.frame_no += 1
        self.new_frame.set()
        if now - self.status_s >= 1.0:
            self.status_s = now
            self._publish_status(now)

    def _publish_status(self, now: float) -> None:
        """``viewer/status``, like every service's, once a second."""
        stats = self.feed.stats.values()
        self.bus.publish(keys.status_topic("viewer"), m.ServiceStatus(
            t=self.feed.sim_t, service="viewer", uptime_s=now - self.start_s, busy_pct=0.0,
            received=sum(s.count for s in stats), published=self.bus.published,
            malformed=sum(s.malformed for s in stats), dropped=self.queue.dropped,
            oversized=self.queue.oversized, restarts=0, errors=self.faults.errors,
            inputs=json.dumps({"/".join(k.split("/")[2:]): st.count
                               for k, st in self.feed.stats.items()})))

    async def run(self, listen: Listen, stop: StopFlag) -> None:
        period_s = 1.0 / self.feed.config.rate_hz
        logging.getLogger("websockets").setLevel(logging.WARNING)  # a line per request is noise
        ThrottledLogs.install("websockets")  # and a line per broken client, held back
        async with serve(self.handler, listen.bind, listen.port,
                         process_request=self.process_request, max_size=2**16,
                         write_limit=2**16) as server:
            port = server.sockets[0].getsockname()[1]
            log.info("viewer at http://%s:%d/", listen.bind, port)
            next_s = time.monotonic()
            while not stop.is_set():
                self._build_frame()
                next_s += period_s
                await asyncio.sleep(max(0.0, next_s - time.monotonic()))
                next_s = max(next_s, time.monotonic() - period_s)
        self._apply(self.teleop.disconnect_all())
        self.queue.close()
