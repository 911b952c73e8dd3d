"""Every Zenoh key expression zencomp uses, and which message type travels on it.

Robot data lives under ``robot/<id>/``; presence (liveliness tokens) under
``zencomp/alive/``; a campaign's progress and results under ``trials/<name>/``; a
mirrored lock-step trial under ``trials/<campaign>/<trial>/``. This module is the
only place that spells a key: it is the public contract that clients in any
language subscribe to.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared import messages as m
from shared.config import ConfigError

DEFAULT_ROBOT_ID = "r0"
DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"


@dataclass(frozen=True)
class Topic:
    """One key under the robot prefix, its message type and who publishes it."""

    leaf: str
    message: type[m.Message]
    publisher: str
    summary: str

    def __hash__(self) -> int:  # equal topics share a leaf; hashing it alone is cheaper
        return hash(self.leaf)

    def key(self, robot_id: str = DEFAULT_ROBOT_ID) -> str:
        """Full key expression for one robot, e.g. ``robot/r0/sim/pose``."""
        return robot_key(robot_id, self.leaf)


def check_name(name: str, what: str = "robot id") -> str:
    """A name used as one key chunk: non-empty, without key-expression syntax."""
    if not name or any(c in name for c in "/*$?#"):
        raise ConfigError(f"{what} {name!r} must be non-empty, without / * $ ? #")
    return name


def robot_prefix(robot_id: str) -> str:
    """Key prefix of one robot; ids may not contain key-expression syntax."""
    return f"robot/{check_name(robot_id)}"


def robot_key(robot_id: str, leaf: str) -> str:
    """Join the robot prefix and a leaf key."""
    return f"{robot_prefix(robot_id)}/{leaf}"


def any_robot_key(leaf: str) -> str:
    """A leaf key of every robot, e.g. ``robot/*/lidar/status``."""
    return f"robot/*/{leaf}"


CLOCK = Topic("sim/clock", m.Clock, "sim", "simulation clock, one per sim tick")
POSE = Topic("sim/pose", m.Pose, "sim", "ground-truth pose (world) and velocity (robot frame)")
CONTACT = Topic("sim/contact", m.Contact, "sim", "sent when a contact with a wall or box begins")
ODOM = Topic("odom", m.Odometry, "sim", "wheel odometry in the odom frame; drifts")
SCAN = Topic("lidar/scan", m.LidarScan, "lidar", "3D LiDAR points, robot frame")
CMD_AUTO = Topic("cmd/auto", m.VelocityCommand, "autonomous controllers",
                 "velocity command, lower priority")
CMD_TELEOP = Topic("cmd/teleop", m.VelocityCommand, "joystick, keyboard, any client",
                   "velocity command, overrides cmd/auto while fresh")
CMD_ESTOP = Topic("cmd/estop", m.EmergencyStop, "teleop, any client",
                  "emergency stop, latched until released; wins over every command")

CONTROLLER_STATE = Topic("controller/state", m.ControllerState, "controller",
                         "state and command of the autonomous controller, per scan")
CONTROLLER_MARKERS = Topic("controller/markers", m.ControllerMarkers, "controller",
                            "what the controller sees and aims at (door, room centre, target)")
COVERAGE_STATS = Topic("coverage/stats", m.CoverageStats, "coverage",
                       "coverage trial progress, 1 Hz of sim time")

CAMERA_IMAGE = Topic("camera/image", m.CameraImage, "camera",
                     "360-degree colour panorama, stamped with the pose it was rendered from")
LOCALISER_POSE = Topic("localiser/pose", m.LocaliserPose, "localiser",
                       "pose estimate from LiDAR corners, per scan")
LOCALISER_FEATURES = Topic("localiser/features", m.LocaliserFeatures, "localiser",
                           "lines, corners, model corners and matches of each scan")

SYNC_TRIAL = Topic("sync/trial", m.SyncTrial, "zencomp trial --sync",
                   "a synchronous trial begins; answer each lidar/scan with one cmd/auto of its t")

TOPICS: tuple[Topic, ...] = (CLOCK, POSE, CONTACT, ODOM, SCAN, CMD_AUTO, CMD_TELEOP, CMD_ESTOP,
                             CONTROLLER_STATE, CONTROLLER_MARKERS, COVERAGE_STATS, CAMERA_IMAGE,
                             LOCALISER_POSE, LOCALISER_FEATURES, SYNC_TRIAL)


STATUS_LEAF = "status"
# services that hold a liveliness token but read no bus input, so publish no status
NO_STATUS_SERVICES = ("teleop", "joystick", "replay")


def status_topic(service: str) -> Topic:
    """``<service>/status``: a service's health, 1 Hz (e.g. ``robot/r0/lidar/status``)."""
    return Topic(f"{check_name(service, 'service name')}/{STATUS_LEAF}", m.ServiceStatus,
                 service, "the service's health, once a second")


CAMPAIGN_LEAVES = {"progress": "put: CampaignProgress, after each recorded trial",
                   "result": "put: TrialOutcome, each recorded trial's result"}


def campaign_key(campaign: str, leaf: str) -> str:
    """A key a campaign mirrors onto Zenoh, e.g. ``trials/a1/progress``."""
    if leaf not in CAMPAIGN_LEAVES:
        raise ValueError(f"no campaign key {leaf!r}; one of {', '.join(CAMPAIGN_LEAVES)}")
    return f"{CAMPAIGN_ROOT}/{check_name(campaign, 'campaign name')}/{leaf}"


ALL_ROBOT_KEYS = "robot/**"  # every robot's keys: what `zencomp record` takes by default
CAMPAIGN_ROOT = "trials"     # campaigns' progress and results
ALIVE_ROOT = "zencomp/alive"


def alive_key(robot_id: str, service: str) -> str:
    """Liveliness token of one service of one robot; either part may be ``*``."""
    return f"{ALIVE_ROOT}/{robot_id}/{service}"


GIVEN_UP_ROOT = "zencomp/given-up"


def given_up_key(robot_id: str, service: str) -> str:
    """Liveliness token ``zencomp up`` holds for a service it stopped restarting."""
    return f"{GIVEN_UP_ROOT}/{robot_id}/{service}"


def trial_prefix(campaign: str, trial_id: str) -> str:
    """Prefix under which a lock-step trial is mirrored: ``trials/<campaign>/<trial>/``."""
    return f"trials/{check_name(campaign, 'campaign name')}/{check_name(trial_id, 'trial id')}/"


def topic_for_key(key: str) -> Topic | None:
    """The topic whose leaf ends a concrete key such as ``robot/r1/lidar/scan``."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != "robot":
        return None
    leaf = "/".join(parts[2:])
    if len(parts) == 4 and parts[3] == STATUS_LEAF:
        return status_topic(parts[2])
    return next((t for t in TOPICS if t.leaf == leaf), None)


def robot_of(key: str) -> str | None:
    """The robot id of a concrete key under ``robot/<id>/``, else None."""
    parts = key.split("/")
    return parts[1] if len(parts) >= 3 and parts[0] == "robot" and parts[1] else None


def key_table_markdown() -> str:
    """The key table as Markdown: one row per field, as kept in ``docs/keys.md``."""
    lines = [
        "# zencomp key space",
        "",
        "Generated from `shared/keys.py` and `shared/messages.py` by `zencomp keys --markdown`;",
        "a test keeps this file in sync. Keys sit under `robot/<id>/` (default id `r0`).",
        f"Payloads are msgpack maps with string field names; every message also has `v` (schema "
        f"version, int, currently {m.SCHEMA_VERSION}), `t` (sim time, s, float) and `seq` (int).",
        "Units are SI; frames follow REP-103 (x forward, y left, z up, yaw counter-clockwise).",
        "",
        "A value outside its field's range makes the whole message malformed: the receiving",
        "service drops it and counts it, exactly as it does a wrong type or a NaN.",
        "",
        "Every field is required unless its type says optional.",
        "",
        "| key | message | publisher | field | type | unit | range | meaning |",
        "|---|---|---|---|---|---|---|---|",
    ]
    header = [(f"`{name}`", kind, unit, rng, doc)
              for name, kind, unit, rng, doc in m.Message.describe(header=True)]
    for i, row in enumerate(header):
        lines.append(("| (every key) | (every message) | | " if i == 0 else "| | | | ")
                     + " | ".join(row) + " |")
    for topic in (*TOPICS, status_topic("<service>")):
        head = f"`robot/<id>/{topic.leaf}`"
        fields = topic.message.describe() or [("", "", "", "", "")]
        for i, (name, kind, unit, rng, doc) in enumerate(fields):
            left = (f"| {head} | {topic.message.__name__} | {topic.publisher} " if i == 0
                    else "| | | ")
            lines.append(f"{left}| `{name}` | {kind} | {unit} | {rng} | {doc} |")
    lines += ["", "## Presence, campaigns and mirrored trials", "",
              "| key | kind | meaning |", "|---|---|---|",
              f"| `{alive_key('<id>', '<service>')}` | liveliness token | held by each running "
              "service (sim, lidar, controller, coverage, ...) |",
              f"| `{given_up_key('<id>', '<service>')}` | liveliness token | held by `zencomp "
              "up` for a service past its restart limit that it gave up on (the rest runs on) |"]
    lines += [f"| `{campaign_key('<name>', leaf)}` | {what.split(':')[0]} | "
              f"{what.split(': ', 1)[-1]} |" for leaf, what in CAMPAIGN_LEAVES.items()]
    lines += [f"| `{trial_prefix('<campaign>', '<trial>')}robot/<id>/...` | mirror | the "
              "messages of a lock-step trial run with `zencomp trial --publish` |", ""]
    return "\n".join(lines)
