"""The secured bus holds against real routers: logins, and who may put and hold what.

The files come from :mod:`services.up.access`, as ``zencomp up`` and compose's start step
(:mod:`services.up.bus_volume`) write them; every role and an anonymous client try every
key family and token.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys
import time

import pytest
import zenoh

from tests.conftest import ROOT, client_config, free_port

pytestmark = pytest.mark.integration


def health(*args: str) -> int:
    return subprocess.run([sys.executable, "-m", "services", "health", *args], cwd=ROOT,
                          capture_output=True, timeout=30).returncode


ROS_CMD_VEL = "*/**/cmd_vel/geometry_msgs::msg::dds_::Twist$*/RIHS01_$*"
DRIVES = ["robot/*/cmd/teleop", "robot/*/cmd/estop", ROS_CMD_VEL]
DRIVERS = ["zencomp/alive/*/teleop", "zencomp/alive/*/joystick", "zencomp/alive/*/foxglove"]
OWN = {  # what each user may put, as docs/security.md says
    "sim": ["robot/*/sim/**", "robot/*/odom"],
    "sensor": ["robot/*/lidar/**", "robot/*/camera/**"],
    "controller": ["robot/*/cmd/auto", "robot/*/controller/**"],
    "localiser": ["robot/*/localiser/**"],
    "evaluator": ["robot/*/coverage/**", "robot/*/accuracy/**", "robot/*/crossing/**"],
    "viewer": ["robot/*/viewer/status", *DRIVES],  # its page drives
    "record": ["robot/*/record/status"], "watcher": [],
    "operator": DRIVES, "foxglove": ["robot/*/foxglove/status", *DRIVES],
    "ros2": ["robot/*/ros2/**", "robot/*/cmd/teleop", "*/**/$*::msg::dds_::$*/RIHS01_$*"],
    "trials": ["trials/**", "robot/*/sync/**"],
    "replay": ["robot/**"],  # a recording speaks for every part that made it
    "supervisor": [],
    "anyone": [*DRIVES, "robot/*/sync/**"],
}
OWN_TOKENS = {  # the liveliness tokens each user may hold
    "sim": ["zencomp/alive/*/sim"], "sensor": ["zencomp/alive/*/lidar", "zencomp/alive/*/camera"],
    "controller": ["zencomp/alive/*/controller"], "localiser": ["zencomp/alive/*/localiser"],
    "evaluator": ["zencomp/alive/*/coverage", "zencomp/alive/*/crossing",
                  "zencomp/alive/*/accuracy"],
    "viewer": ["zencomp/alive/*/viewer"], "record": ["zencomp/alive/*/record"], "watcher": [],
    "operator": DRIVERS, "foxglove": ["zencomp/alive/*/foxglove"],
    "ros2": ["zencomp/alive/*/ros2", "@ros2_lv/**"], "trials": [],
    "replay": ["zencomp/alive/*/replay"], "supervisor": ["zencomp/given-up/**"],
    "anyone": [*DRIVERS, "@ros2_lv/**"],  # a driver's own: when it goes, the base brakes
}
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


TOKENS = [f"zencomp/alive/r0/{s}" for s in ("sim", "lidar", "camera", "controller", "localiser",
                                            "coverage", "crossing", "accuracy", "teleop",
                                            "joystick", "foxglove", "viewer", "record",
                                            "replay", "ros2", "nosuch")] + [
    "zencomp/given-up/r0/sim", "zencomp/given-up/r0/lidar", "zencomp/alive/r1/sim",
    "@ros2_lv/0/" + "ab" * 16 + "/0/0/NN/%/%/node", "some/token"]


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


def may(table: dict, user: str, key: str) -> bool:
    """Whether ``user`` may put (or hold) ``key``."""
    return any(zenoh.KeyExpr(own).includes(zenoh.KeyExpr(key)) for own in table[user])


def test_the_role_table_gives_each_key_family_and_service_token_one_owner() -> None:
    """shared.access.ROLES: of the stack's own keys and tokens, each is one role's (a
    recording put back by replay speaks for all of them); no role holds a stranger's."""
    from shared.access import ROLES

    def owners(key: str, field: str) -> set[str]:
        return {name for name, role in ROLES.items() if name != "replay" and any(
            zenoh.KeyExpr(own).includes(zenoh.KeyExpr(key)) for own in getattr(role, field))}

    for key in KEYS[:19]:
        assert len(owners(key, "puts")) == 1, (key, owners(key, "puts"))
    for token in TOKENS[:8] + TOKENS[11:13] + TOKENS[14:15]:  # the services' own
        assert len(owners(token, "tokens")) == 1, (token, owners(token, "tokens"))
    for key in ("somewhere/else", "0/odom", "robot/r0/anything/else"):
        assert not owners(key, "puts"), key
    for token in ("zencomp/alive/r0/nosuch", "some/token"):
        assert not owners(token, "tokens"), token
    assert owners("zencomp/given-up/r0/sim", "tokens") == {"supervisor"}


def test_the_stack_router_refuses_a_wrong_password_and_no_login(secured, tmp_path) -> None:
    endpoint, access = secured
    with session_of(secured, "sim"):  # its own login: in
        pass
    conf = json.loads(access.role_file("sim").read_text())
    conf["transport"]["auth"]["usrpwd"]["password"] = "guess"
    conf["connect"]["timeout_ms"] = 3000
    wrong = tmp_path / "wrong.json5"
    wrong.write_text(json.dumps(conf))
    with pytest.raises(zenoh.ZError):
        zenoh.open(zenoh.Config.from_file(str(wrong))).close()
    with pytest.raises(zenoh.ZError):  # plain zenoh, no login, on the stack's socket
        zenoh.open(client_config(access.stack_endpoint, timeout_ms=3000)).close()
    with session_of(secured, "anyone"):  # the public router: anyone, no login
        pass


def test_the_default_stack_lets_anyone_drive_and_each_role_speak_for_itself_only(
        secured) -> None:
    """Every user of the secured stack against every key family and token: the anonymous
    client on the public router, and each role logged in on the stack's own."""
    keys_seen: list[tuple[str, bytes]] = []
    with session_of(secured, "viewer") as watcher:
        sub = watcher.declare_subscriber("**", lambda s: keys_seen.append(
            (str(s.key_expr), s.payload.to_bytes())))
        tokens_seen: dict[str, set[str]] = {}
        time.sleep(0.5)
        for user in OWN:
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
                 if payload.decode() in OWN}
    wrong = [(u, k) for u in OWN for k in KEYS if ((u, k) in delivered) !=
             may(OWN, u, k)]
    assert not wrong, wrong
    # the watcher's own tokens are the viewer's; every other user holds exactly its own
    wrong = [(u, t) for u in OWN_TOKENS for t in TOKENS
             if (t in tokens_seen[u]) != may(OWN_TOKENS, u, t)]
    assert not wrong, wrong
    assert {t for t in tokens_seen["anyone"] if t.startswith("zencomp/")} == {
        "zencomp/alive/r0/teleop", "zencomp/alive/r0/joystick", "zencomp/alive/r0/foxglove"}


def test_the_ros2_graph_and_the_cached_map_reach_an_anonymous_client(secured,
                                                                       services) -> None:
    """Wildcards never match `@` chunks: the routers name the ROS 2 graph and the advanced
    publishers' caches, so `ros2 node list` and a late /map work through the public router."""
    import zenoh.ext

    endpoint, access = secured
    fix = json.loads((ROOT / "tests" / "fixtures" / "rmw_zenoh.json").read_text())
    grid = "nav_msgs/msg/OccupancyGrid"
    services("ros2", "--zenoh-config", str(access.role_file("ros2")))
    with session_of(secured, "anyone") as session:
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
            assert time.monotonic() < deadline, "no cached /map through the public router"
            time.sleep(0.05)
        late.undeclare()
        assert sample.payload.to_bytes()[:4] == b"\x00\x01\x00\x00"


@pytest.mark.parametrize("profile", ["secured", "open"])
def test_compose_s_start_step_writes_a_fresh_private_bus_unless_one_is_running(
        profile, tmp_path, services) -> None:
    """services.up.bus_volume, as compose runs it: the folder is the services' user's alone,
    every run has new passwords, a running stack keeps its own, and `open` lets anyone put
    the sim's keys."""
    from services.up import bus_volume

    folder = tmp_path / "bus"
    uid, gid = os.getuid(), os.getgid()
    assert bus_volume.main([str(folder), "acl", str(uid), str(gid)]) == 2  # no such profile
    assert bus_volume.main([str(folder), profile, str(uid), str(gid)]) == 0
    assert stat.S_IMODE(folder.stat().st_mode) == 0o700
    assert all(stat.S_IMODE(f.stat().st_mode) == 0o600 and f.stat().st_uid == uid
               for f in folder.iterdir())
    first = (folder / "sim.json5").read_bytes()
    assert (b'"password"' in first) == (profile == "secured")
    bus_volume.main([str(folder), profile, str(uid), str(gid)])
    assert (folder / "sim.json5").read_bytes() != first or profile == "open"  # fresh logins
    port = free_port()
    access = bus_volume.compose_access(folder)
    for _, args in access.routers():  # on a loopback port here, 0.0.0.0:7447 in compose
        services("router", *[a.replace(bus_volume.PUBLIC_ENDPOINT, f"tcp/127.0.0.1:{port}")
                             for a in args])
    deadline = time.monotonic() + 20
    while health("--zenoh-config", str(access.role_file("viewer"))) and \
            time.monotonic() < deadline:
        time.sleep(0.2)
    access_bytes = (folder / "sim.json5").read_bytes()
    assert "kept" in bus_volume.prepare(folder, profile, uid, gid)  # a running stack's own
    assert (folder / "sim.json5").read_bytes() == access_bytes
    got: list[str] = []
    with zenoh.open(zenoh.Config.from_file(str(access.role_file("viewer")))) as watcher:
        sub = watcher.declare_subscriber("robot/**", lambda s: got.append(str(s.key_expr)))
        with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as anyone:
            time.sleep(0.5)
            anyone.put("robot/r0/sim/pose", b"forged")
            anyone.put("robot/r0/cmd/teleop", b"drive")
            time.sleep(0.5)
        sub.undeclare()
    assert "robot/r0/cmd/teleop" in got
    assert ("robot/r0/sim/pose" in got) == (profile == "open")
