"""The live bridge: the robot's Zenoh keys served to Foxglove or Lichtblick over WebSocket.

Samples are taken from Zenoh's threads into a queue and converted in the bridge's own
loop (:class:`shared.foxglove_view.FoxgloveView`), then logged on the Foxglove SDK's
server. A Teleop panel publishing ``geometry_msgs/Twist`` JSON on a topic ending in
``cmd_vel`` or ``cmd/teleop`` drives the robot through ``cmd/teleop``, by the same gate as
the web view's pages (:class:`shared.teleop_gate.TeleopGate`: clamped to the same speeds,
stopped when a panel goes quiet or away). The SDK's own line per bad client message is
held to one per kind of line per interval (:class:`shared.log_limit.ThrottledLogs`).
"""

from __future__ import annotations

import json
import logging
import math
import queue
import threading
import time
from collections import deque
from typing import Any

import foxglove
import foxglove.channels
import zenoh
from foxglove.websocket import Capability, ChannelView, Client, ClientChannel, ServerListener

from shared import keys
from shared.bus import Bus
from shared.bus.service import StatusBeat, drive
from shared.faults import Faults
from shared.foxglove_view import FoxgloveView, JsonFields
from shared.log_limit import ThrottledLogs
from shared.messages import MessageError, VelocityCommand
from shared.teleop_gate import TeleopGate, TeleopLimits
from shared.wire import MAX_PAYLOAD_BYTES

log = logging.getLogger(__name__)
SAMPLES_MAX = 10_000  # samples waiting for the loop; beyond it the oldest are dropped
STATIC_PERIOD_S = 2.0  # the world and the static transform, again for late subscribers
TELEOP_TOPICS = ("cmd_vel", "cmd/teleop")
TWIST_MAX_BYTES = 4096  # a Twist is about 100 bytes of JSON


def parse_twist(data: bytes) -> tuple[float, float, float] | None:
    """A ``geometry_msgs/Twist`` JSON message, by the bus's range rules, or None."""
    if len(data) > TWIST_MAX_BYTES:
        return None
    try:
        twist = json.loads(data)
        linear, angular = twist["linear"], twist["angular"]
        return (VelocityCommand.check_field("vx", linear["x"]),
                VelocityCommand.check_field("vy", linear["y"]),
                VelocityCommand.check_field("wz", angular["z"]))
    except (ValueError, TypeError, KeyError, RecursionError):  # MessageError is a ValueError
        return None


class TeleopListener(ServerListener):
    """Takes Twist messages from Foxglove clients; the bridge's loop publishes them."""

    def __init__(self) -> None:
        self.channels: set[tuple[int, int]] = set()
        # (client, channel) and its velocity; None for "that panel went away"
        self.commands: queue.SimpleQueue[tuple[tuple[int, int], tuple[float, float, float]
                                               | None]] = queue.SimpleQueue()
        self.malformed = 0
        self.subscribed: set[str] = set()
        self.faults = Faults("foxglove client messages")

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        if channel.topic.rstrip("/").endswith(TELEOP_TOPICS) and channel.encoding == "json":
            self.channels.add((client.id, channel.id))

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self.channels.discard((client.id, client_channel_id))
        self.commands.put(((client.id, client_channel_id), None))  # went away: stop if driving

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        with self.faults.guard("a message of client %s", client.id):
            if (client.id, client_channel_id) not in self.channels:
                return
            twist = parse_twist(data)
            if twist is None:
                self.malformed += 1
            else:
                self.commands.put(((client.id, client_channel_id), twist))

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        self.subscribed.add(channel.topic)


class Bridge:
    """One Foxglove channel per topic, made when its first message comes."""

    def __init__(self, view: FoxgloveView, context: foxglove.Context) -> None:
        self.view, self.context = view, context
        self.channels: dict[str, Any] = {}
        self.received = 0
        self.malformed = 0

    def log_all(self, outputs: list[tuple[str, Any]], log_time_ns: int) -> None:
        for topic, out in outputs:
            channel = self.channels.get(topic)
            if channel is None:
                channel = self.channels[topic] = self._channel(topic, out)
            channel.log(out.fields if isinstance(out, JsonFields) else out, log_time=log_time_ns)

    def _channel(self, topic: str, out: Any) -> Any:
        """A channel of the SDK's schema for its messages; for JSON fields, one whose schema
        is named by the zencomp message type."""
        if isinstance(out, JsonFields):
            schema = foxglove.Schema(name=out.type_name, encoding="jsonschema",
                                     data=out.schema_json())
            return foxglove.Channel(topic, schema=schema, message_encoding="json",
                                    context=self.context)
        kind = getattr(foxglove.channels, f"{type(out).__name__}Channel")
        return kind(topic, context=self.context)

    def take(self, key: str, payload: bytes, log_time_ns: int) -> None:
        self.received += 1
        topic = keys.topic_for_key(key)
        if topic is None:
            return
        try:
            msg = topic.message.from_bytes(payload)
        except MessageError:
            self.malformed += 1
            return
        self.log_all(self.view.convert(key, msg), log_time_ns)


def serve_bridge(bus: Bus, view: FoxgloveView, host: str, port: int, stop: threading.Event,
                 limits: TeleopLimits | None = None) -> None:
    """Serve until ``stop``: Zenoh samples in, Foxglove messages out, teleop back."""
    ThrottledLogs.install("foxglove")
    context = foxglove.Context()
    listener, gate = TeleopListener(), TeleopGate(limits or TeleopLimits())
    server = foxglove.start_server(name="zencomp", host=host, port=port, context=context,
                                   capabilities=[Capability.ClientPublish],
                                   supported_encodings=["json"], server_listener=listener)
    log.info("Foxglove bridge on ws://%s:%d (open it in Foxglove or Lichtblick)", host,
             server.port)
    bridge = Bridge(view, context)
    samples: deque[tuple[str, bytes, int]] = deque(maxlen=SAMPLES_MAX)
    ready = threading.Event()
    counts = {"oversized": 0, "dropped": 0}
    faults, beat = Faults("foxglove"), StatusBeat("foxglove")

    def on_sample(sample: zenoh.Sample) -> None:
        if len(sample.payload) > MAX_PAYLOAD_BYTES:
            counts["oversized"] += 1
            return
        if len(samples) == SAMPLES_MAX:
            counts["dropped"] += 1
        samples.append((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))
        ready.set()

    sub = bus.session.declare_subscriber(keys.robot_key(bus.robot_id, "**"), on_sample)
    last_static = -math.inf
    try:
        while not stop.is_set():
            ready.wait(0.05)
            ready.clear()
            if time.monotonic() - last_static >= STATIC_PERIOD_S:
                bridge.log_all(view.static(), time.time_ns())
                last_static = time.monotonic()
            while samples:
                key, payload, log_time_ns = samples.popleft()
                with faults.guard("a sample on %s", key):
                    bridge.take(key, payload, log_time_ns)
            now = time.monotonic()
            while not listener.commands.empty():
                source, velocity = listener.commands.get()
                drive(bus, gate.disconnect(source) if velocity is None else
                      gate.command(source, *velocity, now))
            drive(bus, gate.tick(now))
            beat.maybe_publish(bus, received=bridge.received,
                               malformed=bridge.malformed + listener.malformed,
                               errors=faults.errors + listener.faults.errors, **counts)
    finally:
        drive(bus, gate.disconnect_all())
        sub.undeclare()
        server.stop()

