"""The documented ``acl`` profile holds against a real router: logins and who may publish what."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from tests.conftest import ROOT, client_config, free_port

pytestmark = pytest.mark.integration
PROFILES = ROOT / "docs" / "zenoh"
ACL = PROFILES / "acl"
ROLES = ("sim", "sensor", "controller", "localiser", "evaluator", "operator", "viewer", "trials",
         "ros2")


def health(*args: str) -> int:
    return subprocess.run([sys.executable, "-m", "services", "health", *args], cwd=ROOT,
                          capture_output=True, timeout=30).returncode


@pytest.fixture
def acl_router(services, tmp_path: Path) -> str:
    """The profile's router config, on a free loopback port; returns its endpoint."""
    port = free_port()
    config = tmp_path / "router.json5"
    config.write_text((ACL / "router.json5").read_text()
                      .replace("/etc/zencomp/acl/credentials.txt", str(ACL / "credentials.txt"))
                      .replace("tcp/0.0.0.0:7447", f"tcp/127.0.0.1:{port}"))
    endpoint = f"tcp/127.0.0.1:{port}"
    services("router", "--zenoh-config", str(config), "--listen", endpoint)
    deadline = time.monotonic() + 20
    while health("--zenoh-config", str(ACL / "viewer.json5"), "--connect", endpoint) \
            and time.monotonic() < deadline:
        time.sleep(0.2)
    return endpoint


def test_every_role_of_both_profiles_has_a_client_config() -> None:
    for profile in ("open", "acl"):
        assert (PROFILES / profile / "router.json5").is_file()
        for role in ROLES:
            assert (PROFILES / profile / f"{role}.json5").is_file(), (profile, role)
    users = {line.split(":")[0] for line in (ACL / "credentials.txt").read_text().split()}
    assert users == set(ROLES)
    for role in ROLES:
        assert f'user: "{role}", password: "{role}-change-me"' in \
            (ACL / f"{role}.json5").read_text()


def test_the_router_refuses_clients_without_the_right_password(acl_router, tmp_path) -> None:
    assert health("--zenoh-config", str(ACL / "sim.json5"), "--connect", acl_router) == 0
    assert health("--connect", acl_router) == 1
    wrong = tmp_path / "wrong.json5"
    wrong.write_text((ACL / "sim.json5").read_text().replace("sim-change-me", "guess"))
    assert health("--zenoh-config", str(wrong), "--connect", acl_router) == 1
    with pytest.raises(zenoh.ZError):  # plain zenoh, no credentials: refused
        zenoh.open(client_config(acl_router, timeout_ms=5000)).close()


OWN = {  # what each user may put, as the profile documents it
    "sim": ["robot/*/sim/**", "robot/*/odom"],
    "sensor": ["robot/*/lidar/**", "robot/*/camera/**"],
    "controller": ["robot/*/cmd/auto", "robot/*/controller/**"],
    "localiser": ["robot/*/localiser/**"],
    "evaluator": ["robot/*/coverage/**", "robot/*/accuracy/**", "robot/*/crossing/**"],
    "operator": ["robot/*/cmd/teleop", "robot/*/cmd/estop", "robot/*/foxglove/status",
                 "*/**/cmd_vel/geometry_msgs::msg::dds_::Twist$*/RIHS01_$*"],  # its ROS node
    "trials": ["trials/**", "robot/*/sync/**"],
    "ros2": ["robot/*/ros2/**", "robot/*/cmd/teleop", "*/**/$*::msg::dds_::$*/RIHS01_$*"],
    "viewer": ["robot/*/viewer/status", "robot/*/record/status"],  # its own status alone
}
RELAYED = {"robot/r0/cmd/teleop": {"operator", "ros2"}}  # the bridge relays /cmd_vel as teleop
ROS_KEYS = ["0/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_" + "3" * 64,
            "7/robot1/scan/sensor_msgs::msg::dds_::LaserScan_/RIHS01_" + "0" * 64,
            "0/cmd_vel/geometry_msgs::msg::dds_::Twist_/RIHS01_" + "9" * 64]
KEYS = ["robot/r0/sim/pose", "robot/r0/sim/clock", "robot/r0/sim/contact", "robot/r0/sim/status",
        "robot/r0/odom", "robot/r0/lidar/scan", "robot/r0/lidar/status", "robot/r0/camera/image",
        "robot/r0/camera/status", "robot/r0/cmd/auto", "robot/r0/controller/state",
        "robot/r0/controller/markers", "robot/r0/controller/status", "robot/r0/localiser/pose",
        "robot/r0/localiser/features", "robot/r0/coverage/stats", "robot/r0/coverage/status",
        "robot/r0/accuracy/status", "robot/r0/crossing/status", "robot/r0/cmd/teleop",
        "robot/r0/cmd/estop", "robot/r0/sync/trial", "robot/r1/odom", "robot/r0/viewer/status",
        "robot/r0/record/status", "robot/r0/foxglove/status", "robot/r0/anything/else",
        "trials/c/progress", "trials/c/t/robot/r0/sim/pose", "somewhere/else", *ROS_KEYS,
        "0/odom", "robot/r0/ros2/status"]


def allowed(user: str, key: str) -> bool:
    return any(zenoh.KeyExpr(own).includes(zenoh.KeyExpr(key)) for own in OWN[user])


def test_the_ownership_table_gives_each_key_family_one_owner() -> None:
    for key in KEYS[:22]:  # every key of the robot's table has exactly one owner
        owners = {user for user in OWN if allowed(user, key)}
        assert owners == RELAYED.get(key, owners) and len(owners) == len(
            RELAYED.get(key, "x")), key
    for key in [*ROS_KEYS[:2], "robot/r0/ros2/status"]:  # ROS 2 topics: the bridge's alone
        assert {user for user in OWN if allowed(user, key)} == {"ros2"}, key
    # /cmd_vel: a user's own ROS 2 node (operator) drives, as the bridge may relay
    assert {user for user in OWN if allowed(user, ROS_KEYS[2])} == {"ros2", "operator"}
    nobody = ["robot/r0/anything/else", "somewhere/else", "0/odom"]
    for key in ("robot/r0/viewer/status", "robot/r0/record/status", "robot/r0/foxglove/status"):
        assert sum(allowed(user, key) for user in OWN) == 1, key  # each service's own
    assert not any(allowed(user, key) for user in OWN for key in nobody)


def test_access_control_lets_each_user_put_exactly_its_own_keys(acl_router) -> None:
    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def keep(sample) -> None:
        with lock:
            got.append((str(sample.key_expr), sample.payload.to_bytes()))

    with zenoh.open(client_config(acl_router, "viewer")) as watcher:
        sub = watcher.declare_subscriber("**", keep)
        time.sleep(0.5)
        for user in OWN:
            with zenoh.open(client_config(acl_router, user)) as session:
                time.sleep(0.3)
                for key in KEYS:
                    session.put(key, user.encode())
                time.sleep(0.3)
        time.sleep(0.5)
        sub.undeclare()
    with lock:
        delivered = {(payload.decode(), key) for key, payload in got}
    wrong = [(user, key, allowed(user, key)) for user in OWN for key in KEYS
             if ((user, key) in delivered) != allowed(user, key)]
    assert not wrong, wrong
    assert len(delivered) == sum(allowed(u, k) for u in OWN for k in KEYS)


def test_under_acl_the_ros2_graph_and_the_cached_map_reach_a_read_only_client(
        acl_router, services) -> None:
    """Wildcards never match `@` chunks: the profile names the ROS 2 graph and the advanced
    publishers' caches, so `ros2 node list` and a late /map work for any user."""
    import json as json_

    import zenoh.ext

    fix = json_.loads((ROOT / "tests" / "fixtures" / "rmw_zenoh.json").read_text())
    grid = "nav_msgs/msg/OccupancyGrid"
    services("ros2", "--zenoh-config", str(ACL / "ros2.json5"), "--connect", acl_router)
    with zenoh.open(client_config(acl_router, "viewer")) as session:
        deadline = time.monotonic() + 30
        while not (nodes := [r for r in session.liveliness().get("@ros2_lv/0/**", timeout=2.0)
                             if r.ok is not None and "/NN/" in str(r.ok.key_expr)]):
            assert time.monotonic() < deadline, "the bridge's node never showed"
            time.sleep(0.2)
        assert str(nodes[0].ok.key_expr).endswith("/NN/%/%/zencomp_r0")
        late = zenoh.ext.declare_advanced_subscriber(
            session, f"0/map/nav_msgs::msg::dds_::OccupancyGrid_/{fix['jazzy_type_hashes'][grid]}",
            history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
            handler=zenoh.handlers.FifoChannel(4))
        deadline = time.monotonic() + 20
        while (sample := late.try_recv()) is None:
            assert time.monotonic() < deadline, "no cached /map under acl"
            time.sleep(0.05)
        late.undeclare()
        assert sample.payload.to_bytes()[:4] == b"\x00\x01\x00\x00"
        # a read-only user may not stand in the ROS 2 graph
        fake = session.liveliness().declare_token("@ros2_lv/0/" + "ab" * 16 + "/0/0/NN/%/%/fake")
        time.sleep(0.5)
        with zenoh.open(client_config(acl_router, "ros2")) as other:
            seen = [str(r.ok.key_expr) for r in other.liveliness().get("@ros2_lv/0/**",
                                                                          timeout=2.0) if r.ok]
        fake.undeclare()
        assert not any(k.endswith("/fake") for k in seen) and any("/NN/" in k for k in seen)


OWN_TOKENS = {  # the liveliness tokens each user may hold, as the profile documents them
    "sim": ["zencomp/alive/*/sim"], "sensor": ["zencomp/alive/*/lidar", "zencomp/alive/*/camera"],
    "controller": ["zencomp/alive/*/controller"], "localiser": ["zencomp/alive/*/localiser"],
    "evaluator": ["zencomp/alive/*/coverage", "zencomp/alive/*/crossing",
                  "zencomp/alive/*/accuracy"],
    "operator": ["zencomp/alive/*/teleop", "zencomp/alive/*/joystick",
                 "zencomp/alive/*/foxglove", "@ros2_lv/**"],
    "trials": ["zencomp/alive/*/replay"], "ros2": ["zencomp/alive/*/ros2", "@ros2_lv/**"],
    "viewer": ["zencomp/alive/*/viewer", "zencomp/alive/*/record"],
}
TOKENS = [f"zencomp/alive/r0/{s}" for s in ("sim", "lidar", "camera", "controller", "localiser",
                                            "coverage", "crossing", "accuracy", "teleop",
                                            "joystick", "foxglove", "viewer", "record",
                                            "replay", "ros2", "nosuch")] + [
    "zencomp/given-up/r0/sim", "zencomp/given-up/r0/lidar", "zencomp/alive/r1/sim",
    "@ros2_lv/0/" + "ab" * 16 + "/0/0/NN/%/%/node", "some/token"]


def holds(user: str, token: str) -> bool:
    return any(zenoh.KeyExpr(own).includes(zenoh.KeyExpr(token)) for own in OWN_TOKENS[user])


def test_access_control_lets_each_user_hold_exactly_its_own_liveliness_tokens(
        acl_router) -> None:
    """Liveliness is filtered like puts: no user can make health or doctor believe in a
    service it is not, nor hold the supervisor's given-up tokens."""
    nobody = ["zencomp/alive/r0/nosuch", "zencomp/given-up/r0/sim", "zencomp/given-up/r0/lidar",
              "some/token"]
    assert not any(holds(u, t) for u in OWN_TOKENS for t in nobody)
    for token in set(TOKENS[:15]) | {"zencomp/alive/r1/sim"}:  # every service's: one role
        assert sum(holds(u, token) for u in OWN_TOKENS) == 1, token
    seen: dict[str, set[str]] = {}
    with zenoh.open(client_config(acl_router, "viewer")) as watcher:
        for user in OWN_TOKENS:
            with zenoh.open(client_config(acl_router, user)) as session:
                held = [session.liveliness().declare_token(t) for t in TOKENS]
                time.sleep(0.4)
                seen[user] = {str(r.ok.key_expr) for pattern in ("zencomp/**", "some/**",
                                                                 "@ros2_lv/**")
                              for r in watcher.liveliness().get(pattern, timeout=2.0) if r.ok}
                for token in held:
                    token.undeclare()
            time.sleep(0.3)
    wrong = [(user, token) for user in OWN_TOKENS for token in TOKENS
             if (token in seen[user]) != holds(user, token)]
    assert not wrong, wrong


ANYONE_PUTS = ["robot/*/cmd/teleop", "robot/*/cmd/estop", "robot/*/sync/**",
               "*/**/cmd_vel/geometry_msgs::msg::dds_::Twist$*/RIHS01_$*"]
# no operator role on the default stack (anyone drives), a supervisor (zencomp up itself)
DEFAULT_OWN = {**{u: k for u, k in OWN.items() if u != "operator"}, "supervisor": [],
               "viewer": OWN["viewer"] + ANYONE_PUTS[:2],  # the web view drives for its pages
               "replay": ["robot/**"],  # a recording speaks for every part that made it
               "anyone": ANYONE_PUTS}
DEFAULT_TOKENS = {**{u: t for u, t in OWN_TOKENS.items() if u != "operator"},
                  "trials": [], "replay": ["zencomp/alive/*/replay"],
                  "supervisor": ["zencomp/given-up/**"],
                  "anyone": ["@ros2_lv/**", "zencomp/alive/*/teleop", "zencomp/alive/*/joystick",
                             "zencomp/alive/*/foxglove"]}  # a driver's own: it brakes the base


@pytest.fixture
def secured(services):
    """The two routers ``zencomp up`` runs by default, from its own generated configs."""
    from services.up.launcher import UpConfig
    config = UpConfig(listen=f"tcp/127.0.0.1:{free_port()}")
    access = config.access
    access.prepare()
    try:
        for _, args in access.routers():
            services("router", *args)
        deadline = time.monotonic() + 20
        while health("--zenoh-config", str(access.role_file("viewer"))) and \
                time.monotonic() < deadline:
            time.sleep(0.2)
        yield config.listen, access
    finally:
        shutil.rmtree(access.folder, ignore_errors=True)


def session_of(secured, user: str):
    """A session of ``user``: its role file on the stack's router, or, for "anyone", no
    login on the public router."""
    endpoint, access = secured
    if user == "anyone":
        return zenoh.open(client_config(endpoint))
    return zenoh.open(zenoh.Config.from_file(str(access.role_file(user))))


def test_the_default_stack_lets_anyone_drive_and_each_role_speak_for_itself_only(
        secured) -> None:
    """Every user of the secured stack against every key family and token: the anonymous
    client on the public router, and each role logged in on the stack's own."""
    def may(table, user, key) -> bool:
        return any(zenoh.KeyExpr(own).includes(zenoh.KeyExpr(key))
                   for own in table[user] + (table["anyone"] if user != "anyone" else []))

    keys_seen: list[tuple[str, bytes]] = []
    with session_of(secured, "viewer") as watcher:
        sub = watcher.declare_subscriber("**", lambda s: keys_seen.append(
            (str(s.key_expr), s.payload.to_bytes())))
        tokens_seen: dict[str, set[str]] = {}
        time.sleep(0.5)
        for user in DEFAULT_OWN:
            with session_of(secured, user) as session:
                held = [session.liveliness().declare_token(t) for t in TOKENS]
                time.sleep(0.3)
                for key in KEYS:
                    session.put(key, user.encode())
                time.sleep(0.4)
                tokens_seen[user] = {str(r.ok.key_expr) for pattern in (
                    "zencomp/**", "some/**", "@ros2_lv/**") for r in watcher.liveliness().get(
                        pattern, timeout=2.0) if r.ok}
                for token in held:
                    token.undeclare()
            time.sleep(0.3)
        sub.undeclare()
    delivered = {(payload.decode(), key) for key, payload in keys_seen
                 if payload.decode() in DEFAULT_OWN}
    wrong = [(u, k) for u in DEFAULT_OWN for k in KEYS if ((u, k) in delivered) !=
             may(DEFAULT_OWN, u, k)]
    assert not wrong, wrong
    # the watcher's own tokens are the viewer's; every other user holds exactly its own
    wrong = [(u, t) for u in DEFAULT_TOKENS for t in TOKENS
             if (t in tokens_seen[u]) != may(DEFAULT_TOKENS, u, t)]
    assert not wrong, wrong
    assert {t for t in tokens_seen["anyone"] if t.startswith("zencomp/")} == {
        "zencomp/alive/r0/teleop", "zencomp/alive/r0/joystick", "zencomp/alive/r0/foxglove"}
