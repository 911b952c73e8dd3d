"""Who may speak for what on a secured bus: each role's keys and liveliness tokens.

A pure table and the Zenoh access-control documents made from it. ``zencomp up`` secures
its stack with them (:mod:`services.up.access`): every service logs in as its role on a
private router, and anyone else reaches the stack through a public router that lets an
anonymous client subscribe to everything, query, and put only what an operator may
(:data:`ANYONE`). Compose's start step writes the same files into a volume
(:mod:`services.up.bus_volume`).
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.keys import (
    ALL_ROBOT_KEYS,
    CAMPAIGN_ROOT,
    GIVEN_UP_ROOT,
    alive_key,
    any_robot_key,
)

ROS_TOPIC = "*/**/$*::msg::dds_::$*/RIHS01_$*"  # any ROS 2 topic on rmw_zenoh's keys
ROS_CMD_VEL = "*/**/cmd_vel/geometry_msgs::msg::dds_::Twist$*/RIHS01_$*"  # Twist(Stamped)
ROS_GRAPH = "@ros2_lv/**"   # ROS 2 graph tokens (wildcards never match an @ chunk)
ROS_CACHE = "*/**/@adv/**"  # zenoh-ext advanced publishers' caches and their tokens
WATCHING = ("declare_subscriber", "declare_queryable", "query", "reply",
            "declare_liveliness_subscriber", "liveliness_query")
PUTS = ("put", "delete")


def alive(*services: str) -> tuple[str, ...]:
    return tuple(alive_key("*", service) for service in services)


def robot(*leaves: str) -> tuple[str, ...]:
    """Key expressions of these leaves, of every robot (``sim/**`` -> ``robot/*/sim/**``)."""
    return tuple(any_robot_key(leaf) for leaf in leaves)


@dataclass(frozen=True)
class Role:
    """What one user may put and which liveliness tokens it may hold (besides watching)."""

    name: str
    puts: tuple[str, ...]
    tokens: tuple[str, ...]
    serves: tuple[str, ...] = ()  # @-chunk keys it may answer queries and put on


OPERATOR_PUTS = (*robot("cmd/teleop", "cmd/estop"), ROS_CMD_VEL)
# a driver's own token (the terminal teleop's, a joystick's, a Foxglove bridge's) is what
# an operator may hold too: when it goes away, the base brakes at once, not at its timeout
DRIVERS = alive("teleop", "joystick", "foxglove")
ANYONE = Role("anyone", (*OPERATOR_PUTS, *robot("sync/**")), (*DRIVERS, ROS_GRAPH))
ROLES = {role.name: role for role in (
    Role("sim", robot("sim/**", "odom"), alive("sim")),
    Role("sensor", robot("lidar/**", "camera/**"), alive("lidar", "camera")),
    Role("controller", robot("cmd/auto", "controller/**"), alive("controller")),
    Role("localiser", robot("localiser/**"), alive("localiser")),
    Role("evaluator", robot("coverage/**", "accuracy/**", "crossing/**"),
         alive("coverage", "crossing", "accuracy")),
    # the web view drives for its pages; the recorder only watches
    Role("viewer", (*OPERATOR_PUTS, *robot("viewer/status")), alive("viewer")),
    Role("record", robot("record/status"), alive("record")),
    Role("watcher", (), ()),  # a trusted client that may watch only (a bridge kept read-only)
    # a driver inside the stack (the joystick): what anyone may, logged in
    Role("operator", OPERATOR_PUTS, DRIVERS),
    Role("foxglove", (*OPERATOR_PUTS, *robot("foxglove/status")), alive("foxglove")),
    Role("ros2", (*robot("ros2/**", "cmd/teleop"), ROS_TOPIC), (*alive("ros2"), ROS_GRAPH),
         serves=(ROS_GRAPH, ROS_CACHE)),
    Role("trials", (f"{CAMPAIGN_ROOT}/**", *robot("sync/**")), ()),
    # a recording put back onto the live keys speaks for every part that made it
    Role("replay", (ALL_ROBOT_KEYS,), alive("replay")),
    Role("supervisor", (), (f"{GIVEN_UP_ROOT}/**",)),
)}
# which role each service of the stack logs in as
SERVICE_ROLES = {"sim": "sim", "lidar": "sensor", "camera": "sensor", "controller": "controller",
                 "localiser": "localiser", "evaluator": "evaluator", "viewer": "viewer",
                 "record": "record", "ros2": "ros2",
                 "joystick": "operator", "foxglove": "foxglove"}


def _rules(role: Role) -> list[dict]:
    rules = []
    if role.puts:
        rules.append({"id": f"{role.name}-puts", "permission": "allow", "flows": ["ingress"],
                      "messages": list(PUTS), "key_exprs": list(role.puts)})
    if role.tokens:
        rules.append({"id": f"{role.name}-tokens", "permission": "allow", "flows": ["ingress"],
                      "messages": ["liveliness_token"], "key_exprs": list(role.tokens)})
    if role.serves:
        rules.append({"id": f"{role.name}-serves", "permission": "allow", "flows": ["ingress"],
                      "messages": ["liveliness_token", "declare_queryable", *PUTS],
                      "key_exprs": list(role.serves)})
    return rules


def _everyone() -> list[dict]:
    """What every subject may: watch everything, and receive everything let through."""
    every = ["**", ROS_GRAPH, ROS_CACHE]
    return [{"id": "everyone-watches", "permission": "allow", "flows": ["ingress", "egress"],
             "messages": list(WATCHING), "key_exprs": every},
            {"id": "everyone-receives", "permission": "allow", "flows": ["egress"],
             "messages": [*PUTS, "liveliness_token"], "key_exprs": every}]


def access_control(subjects: dict[str, dict], rights: dict[str, Role | None]) -> dict:
    """An ``access_control`` section: default deny; each subject (id -> its attributes,
    e.g. ``{"usernames": ["sim"]}``) may watch, and put and hold what its role says
    (None: everything, for a trusted link)."""
    rules, policies = _everyone(), []
    rules.append({"id": "trusted", "permission": "allow", "flows": ["ingress"],
                  "messages": [*PUTS, "liveliness_token", "declare_queryable"],
                  "key_exprs": ["**", ROS_GRAPH, ROS_CACHE]})
    roles = {role.name: role for role in rights.values() if role is not None}
    for role in roles.values():
        rules += _rules(role)
    policies.append({"id": "everyone", "rules": ["everyone-watches", "everyone-receives"],
                     "subjects": list(subjects)})
    for subject, role in rights.items():
        names = ["trusted"] if role is None else [r["id"] for r in _rules(role)]
        if names:
            policies.append({"id": f"{subject}-rights", "rules": names, "subjects": [subject]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": s, **attrs} for s, attrs in subjects.items()],
            "policies": policies}
