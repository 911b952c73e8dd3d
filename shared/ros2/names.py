"""rmw_zenoh's key expressions, liveliness tokens and QoS strings, spelled as it spells them.

From rmw_zenoh's design document and its ``liveliness_utils.cpp`` (Jazzy 0.2.4 and later;
Kilted and Rolling write the same): a topic's data travel on
``<domain>/<topic without its outer slashes>/<DDS type>/<type hash>``; every node and
endpoint declares a liveliness token under ``@ros2_lv/<domain>/<session id>/...`` whose
name parts have each ``/`` written ``%``; the token's last part is the QoS, each field
left empty where it is rmw_zenoh's default. The fixtures in ``tests/test_ros2_wire.py``
hold these strings to the ones rmw_zenoh documents and publishes.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.config import ConfigError

LIVELINESS_ROOT = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION = "NN", "MP", "MS"
DEFAULT_DEPTH = 42  # rmw_zenoh's own default history depth: a depth of 42 is written empty
RELIABLE, BEST_EFFORT = 1, 2        # rmw_qos_reliability_policy_e
TRANSIENT_LOCAL, VOLATILE = 1, 2    # rmw_qos_durability_policy_e
DOMAIN_MAX = 232  # ROS 2's largest domain id


@dataclass(frozen=True)
class Qos:
    """The QoS of one endpoint (history keep-last; deadline, lifespan and liveliness default)."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    depth: int = 10

    def __post_init__(self) -> None:
        if self.reliability not in (RELIABLE, BEST_EFFORT) or \
                self.durability not in (TRANSIENT_LOCAL, VOLATILE) or self.depth < 1:
            raise ConfigError(f"unsupported QoS {self}")

    def token(self) -> str:
        """The QoS part of a liveliness token, e.g. ``::,10:,:,:,,`` (reliable, volatile, 10)."""
        rel = "" if self.reliability == RELIABLE else str(self.reliability)
        dur = "" if self.durability == VOLATILE else str(self.durability)
        depth = "" if self.depth == DEFAULT_DEPTH else str(self.depth)
        # reliability : durability : history,depth : deadline : lifespan : liveliness
        return f"{rel}:{dur}:,{depth}:,:,:,,"


DEFAULT_QOS = Qos()                                        # rclcpp's QoS(10)
SENSOR_QOS = Qos(BEST_EFFORT, VOLATILE, 5)                 # rclcpp's SensorDataQoS
LATCHED_QOS = Qos(RELIABLE, TRANSIENT_LOCAL, 1)            # /tf_static, /map


def dds_type(ros_type: str) -> str:
    """``nav_msgs/msg/Odometry`` -> ``nav_msgs::msg::dds_::Odometry_`` (the name on the wire)."""
    package, kind, name = ros_type.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def fully_qualified(namespace: str, name: str) -> str:
    """A topic or node name under ``namespace`` (``/`` for none): ``/robot1`` + ``odom``."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


def check_domain(domain: int) -> int:
    """A ROS 2 domain id, 0 to :data:`DOMAIN_MAX`."""
    if not 0 <= domain <= DOMAIN_MAX:
        raise ConfigError(f"ROS 2 domain id {domain}: give 0 to {DOMAIN_MAX}")
    return domain


def check_node_name(name: str) -> str:
    """A ROS 2 node name: a letter or ``_``, then letters, digits and ``_`` (no ``/``)."""
    if not name or not (name[0].isalpha() or name[0] == "_") or \
            not name.replace("_", "").isalnum() or not name.isascii():
        raise ConfigError(f"ROS 2 node name {name!r}: letters, digits and _, not starting "
                          "with a digit")
    return name


def node_name_for(robot: str) -> str:
    """The bridge's default node name for a robot id: ``zencomp_<id>``, every character a
    ROS 2 name cannot hold written ``_``."""
    return "zencomp_" + "".join(ch if ch.isascii() and (ch.isalnum() or ch == "_") else "_"
                                for ch in robot)


def check_namespace(namespace: str) -> str:
    """A ROS 2 namespace: ``/`` or ``/a/b``, each part letters, digits and underscores."""
    parts = namespace.strip("/").split("/") if namespace.strip("/") else []
    if not namespace.startswith("/") or not all(p and (p[0].isalpha() or p[0] == "_") and
                                                p.replace("_", "").isalnum() for p in parts):
        raise ConfigError(f"ROS 2 namespace {namespace!r}: give / or /a/b (letters, digits, _)")
    return "/" + "/".join(parts) if parts else "/"


def data_key(domain: int, topic: str, ros_type: str, type_hash: str) -> str:
    """The key a topic's samples are put on."""
    return f"{domain}/{topic.strip('/')}/{dds_type(ros_type)}/{type_hash}"


def mangle(name: str) -> str:
    """A name as a token part: every ``/`` written ``%`` (``/`` itself is ``%``)."""
    return name.replace("/", "%")


@dataclass(frozen=True)
class NodeName:
    """Where a node's tokens live: domain, session id, node id, namespace, name."""

    domain: int
    zid: str
    node_id: int
    namespace: str
    name: str
    enclave: str = "/"

    def _head(self, entity_id: int, kind: str) -> str:
        return "/".join([LIVELINESS_ROOT, str(self.domain), self.zid, str(self.node_id),
                         str(entity_id), kind, mangle(self.enclave), mangle(self.namespace),
                         self.name])

    def token(self) -> str:
        """The node's own token (``ros2 node list``)."""
        return self._head(self.node_id, NODE)

    def endpoint_token(self, entity_id: int, kind: str, topic: str, ros_type: str,
                       type_hash: str, qos: Qos) -> str:
        """A publisher's (``MP``) or subscription's (``MS``) token (``ros2 topic list -t``)."""
        return "/".join([self._head(entity_id, kind), mangle(topic), dds_type(ros_type),
                         type_hash, qos.token()])
