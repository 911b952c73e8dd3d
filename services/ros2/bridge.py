"""The ROS 2 bridge's shell: rmw_zenoh's tokens, keys and attachments on a Zenoh session.

Declares the node's liveliness token and one per publisher (``MP``) and subscription
(``MS``), as rmw_zenoh does, so ``ros2 node list`` and ``ros2 topic list -t`` see them;
puts each translated message on its data key with the 33-byte attachment; publishes the
transient-local topics (``/tf_static``, ``/map``) through zenoh-ext's advanced publisher
with a history cache, as rmw_zenoh does, so late joiners get them. ``/cmd_vel`` samples
(``Twist`` or ``TwistStamped``) are queued by the callback and judged in the loop: one
without rmw_zenoh's attachment, of another type hash, or not decoding is dropped and
counted; the newest good one each turn goes to ``cmd/teleop`` through the gate every
remote driver passes (:class:`shared.teleop_gate.TeleopGate`: the web view's speed limits,
and a stop when ``/cmd_vel`` goes quiet while driving).
"""

from __future__ import annotations

import itertools
import logging
import struct
import threading
import time
from collections import deque
from dataclasses import dataclass

import zenoh
import zenoh.ext
from rosbags.serde import SerdeError

from shared import keys
from shared.bus import Bus
from shared.bus.inbox import Inbox
from shared.bus.service import StatusBeat, drive
from shared.faults import Faults
from shared.messages import MessageError, VelocityCommand
from shared.ros2 import convert as c
from shared.ros2.attachment import Attachment, AttachmentError, gid_of
from shared.ros2.names import (
    PUBLISHER,
    RELIABLE,
    SUBSCRIPTION,
    TRANSIENT_LOCAL,
    NodeName,
    data_key,
    fully_qualified,
)
from shared.ros2.topics import CMD_VEL, PUBLISHED, SOURCES, RosTopic, Translator
from shared.teleop_gate import TeleopGate, TeleopLimits

log = logging.getLogger(__name__)
CMD_QUEUE = 256          # /cmd_vel samples waiting for the loop; beyond it the oldest go
CMD_MAX_BYTES = 4096     # a Twist is 52 bytes of CDR, a TwistStamped a few more
HEARTBEAT_S = 0.5        # rmw_zenoh's sporadic heartbeat for reliable transient-local


@dataclass(frozen=True)
class RosSide:
    """Where the bridge appears to ROS 2."""

    domain: int
    namespace: str
    node: str


class Endpoint:
    """One publisher: its key, its token, its GID and its sequence numbers."""

    def __init__(self, session: zenoh.Session, node: NodeName, entity_id: int,
                 topic: RosTopic, namespace: str, domain: int) -> None:
        name = fully_qualified(namespace, topic.name)
        type_hash = c.type_hash(topic.ros_type)
        self.topic, self.key = topic, data_key(domain, name, topic.ros_type, type_hash)
        token = node.endpoint_token(entity_id, PUBLISHER, name, topic.ros_type, type_hash,
                                    topic.qos)
        self.gid, self.sequence, self.published = gid_of(token), itertools.count(1), 0
        self.token = session.liveliness().declare_token(token)
        reliable = topic.qos.reliability == RELIABLE
        reliability = zenoh.Reliability.RELIABLE if reliable else zenoh.Reliability.BEST_EFFORT
        if topic.qos.durability == TRANSIENT_LOCAL:  # late joiners get the last samples
            # as rmw_zenoh: a cache of depth samples, and miss detection for reliable ones
            self.pub = zenoh.ext.declare_advanced_publisher(
                session, self.key, cache=zenoh.ext.CacheConfig(max_samples=topic.qos.depth),
                sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    sporadic_heartbeat=HEARTBEAT_S) if reliable else None,
                publisher_detection=True, reliability=reliability)
        else:
            self.pub = session.declare_publisher(self.key, reliability=reliability)

    def put(self, msg: object) -> None:
        att = Attachment(next(self.sequence), time.time_ns(), self.gid).to_bytes()
        self.pub.put(c.to_cdr(msg, self.topic.ros_type), attachment=att)
        self.published += 1

    def close(self) -> None:
        self.pub.undeclare()
        self.token.undeclare()


class CmdVel:
    """``/cmd_vel`` subscriptions (both types) and the checks each sample must pass."""

    def __init__(self, session: zenoh.Session, node: NodeName, ids: itertools.count,
                 side: RosSide, wake: threading.Event) -> None:
        name = fully_qualified(side.namespace, "cmd_vel")
        self.types = {}
        self.tokens = []
        for topic in CMD_VEL:
            type_hash = c.type_hash(topic.ros_type)
            self.types[data_key(side.domain, name, topic.ros_type, type_hash)] = topic.ros_type
            self.tokens.append(session.liveliness().declare_token(node.endpoint_token(
                next(ids), SUBSCRIPTION, name, topic.ros_type, type_hash, topic.qos)))
        self.samples: deque[tuple[str, bytes, bytes | None]] = deque(maxlen=CMD_QUEUE)
        self.received = self.malformed = self.dropped = 0
        self.ready = wake
        # every type and hash of the name (two chunks after it, not a topic nested under
        # it): a sample of another type or hash is seen and counted
        self.sub = session.declare_subscriber(f"{side.domain}/{name.strip('/')}/*/*",
                                              self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        if len(self.samples) == CMD_QUEUE:
            self.dropped += 1
        att = sample.attachment.to_bytes() if sample.attachment is not None else None
        payload = sample.payload.to_bytes() if len(sample.payload) <= CMD_MAX_BYTES else b""
        self.samples.append((str(sample.key_expr), payload, att))
        self.ready.set()

    def newest(self) -> tuple[float, float, float] | None:
        """The newest good command among those waiting (the others are judged and counted)."""
        best = None
        while self.samples:
            key, payload, att = self.samples.popleft()
            self.received += 1
            try:
                ros_type = self.types[key]  # KeyError: another type or hash
                if att is None:
                    raise AttachmentError("no attachment")
                Attachment.from_bytes(att)
                vx, vy, wz = c.velocity(c.from_cdr(payload, ros_type), ros_type)
                best = (VelocityCommand.check_field("vx", vx),
                        VelocityCommand.check_field("vy", vy),
                        VelocityCommand.check_field("wz", wz))
            except (KeyError, AttachmentError, SerdeError, MessageError, ValueError,
                    struct.error, IndexError, TypeError, UnicodeDecodeError):
                self.malformed += 1
        return best

    def close(self) -> None:
        self.sub.undeclare()
        for token in self.tokens:
            token.undeclare()


def serve_ros2(bus: Bus, ros: zenoh.Session, side: RosSide, translator: Translator,
               static: list, stop: threading.Event) -> None:
    """Until ``stop``: zencomp's keys in, ROS 2 topics out, ``/cmd_vel`` back."""
    ids = itertools.count()
    node = NodeName(side.domain, str(ros.zid()), next(ids), side.namespace, side.node)
    node_token = ros.liveliness().declare_token(node.token())
    wake = threading.Event()
    inboxes: list[tuple[keys.Topic, Inbox]] = [(t, bus.inbox(t, latest=False, wake=wake))
                                                for t in SOURCES]
    endpoints = {t.name: Endpoint(ros, node, next(ids), t, side.namespace, side.domain)
                 for t in PUBLISHED}
    cmd, gate = CmdVel(ros, node, ids, side, wake), TeleopGate(TeleopLimits())
    faults, beat = Faults("ros2"), StatusBeat("ros2")

    log.info("ROS 2 node %s in namespace %s on domain %d: %d topics, /cmd_vel taken",
             side.node, side.namespace, side.domain, len(endpoints))
    try:
        for topic, msg in static:
            endpoints[topic.name].put(msg)
        while not stop.is_set():
            wake.wait(0.05)
            wake.clear()
            for topic, inbox in inboxes:
                while (msg := inbox.poll()) is not None:
                    with faults.guard("%s at t=%.3f", topic.leaf, msg.t):
                        for out, ros_msg in translator.take(topic, msg):
                            endpoints[out.name].put(ros_msg)
            now = time.monotonic()
            if (command := cmd.newest()) is not None:
                drive(bus, gate.command(CMD_VEL[0].name, *command, now))
            drive(bus, gate.tick(now))
            beat.maybe_publish(
                bus, received=sum(i.received for _, i in inboxes) + cmd.received,
                malformed=sum(i.malformed for _, i in inboxes) + cmd.malformed,
                errors=faults.errors, dropped=sum(i.overflowed for _, i in inboxes) +
                cmd.dropped, oversized=sum(i.oversized for _, i in inboxes))
    finally:
        drive(bus, gate.disconnect_all())
        cmd.close()
        for endpoint in endpoints.values():
            endpoint.close()
        for _, inbox in inboxes:
            inbox.close()
        node_token.undeclare()
