"""A recording in ROS 2's own MCAP profile: the ROS 2 bridge's topics, CDR, ``ros2msg``.

``zencomp record --ros2`` writes what ``ros2 bag record`` would have written of the bridge:
one channel per ROS 2 topic (``/odom``, ``/tf``, ``/scan``, ...), message encoding ``cdr``,
each with its type's ``ros2msg`` definition as the schema, in a file of profile ``ros2``, so
``ros2 bag play`` and Foxglove's ROS 2 mode read it. The messages are made by the same
:class:`~shared.ros2.topics.Translator` as the live bridge's. Needs the ``ros2`` extra.
"""

from __future__ import annotations

from typing import Any

from shared import keys
from shared.messages import Message
from shared.ros2 import convert as c
from shared.ros2.names import TRANSIENT_LOCAL, fully_qualified
from shared.ros2.topics import BridgeConfig, RosTopic, Translator, mounts_from, static_messages
from shared.world import World

PROFILE = "ros2"
SCHEMA_ENCODING, MESSAGE_ENCODING = "ros2msg", "cdr"
# rosbag2 keeps each topic's QoS in the channel's metadata; a transient-local topic is
# played back latched only with it
QOS_YAML = ("- history: 1\n  depth: {depth}\n  reliability: {reliability}\n  durability: "
            "{durability}\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:"
            "\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n"
            "  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
            "  avoid_ros_namespace_conventions: false\n")


class Ros2Channels:
    """Turns zencomp messages into ROS 2 messages on a writer's channels."""

    def __init__(self, writer: Any, world: World | None, namespace: str = "/") -> None:
        from services.core.registry import SENSORS

        mounts = mounts_from(SENSORS.get("lidar").config(), SENSORS.get("camera").config())
        config = BridgeConfig()
        self.writer, self.namespace = writer, namespace
        self.translator = Translator(config, mounts)
        self.pending_static = static_messages(world, config, mounts)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def _channel(self, topic: RosTopic) -> int:
        if topic.name not in self._channels:
            if topic.ros_type not in self._schemas:
                text, _ = c.store().generate_msgdef(topic.ros_type, ros_version=2)
                self._schemas[topic.ros_type] = self.writer.register_schema(
                    topic.ros_type, SCHEMA_ENCODING, text.encode())
            qos = QOS_YAML.format(depth=topic.qos.depth, reliability=topic.qos.reliability,
                                  durability=topic.qos.durability)
            self._channels[topic.name] = self.writer.register_channel(
                fully_qualified(self.namespace, topic.name), MESSAGE_ENCODING,
                self._schemas[topic.ros_type], metadata={"offered_qos_profiles": qos})
        return self._channels[topic.name]

    def write(self, topic: keys.Topic, msg: Message, log_time_ns: int) -> None:
        """The ROS 2 messages ``msg`` makes; the static ones first, before the first."""
        static, self.pending_static = self.pending_static, []
        for ros_topic, ros_msg in [*static, *self.translator.take(topic, msg)]:
            stamp_ns = log_time_ns if ros_topic.qos.durability == TRANSIENT_LOCAL else \
                round(msg.t * 1e9)
            self.writer.add_message(self._channel(ros_topic), log_time=log_time_ns,
                                    publish_time=stamp_ns,
                                    data=c.to_cdr(ros_msg, ros_topic.ros_type))

