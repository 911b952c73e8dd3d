"""The documented router authentication works: clients without the credentials are refused."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, free_port

pytestmark = pytest.mark.integration
DOCS = ROOT / "docs" / "zenoh"


def health(*args: str) -> int:
    return subprocess.run([sys.executable, "-m", "services", "health", *args], cwd=ROOT,
                          capture_output=True, timeout=30).returncode


def test_router_with_user_password_auth_refuses_strangers(services, tmp_path: Path) -> None:
    port = free_port()
    config = tmp_path / "router-auth.json5"
    config.write_text((DOCS / "router-auth.json5").read_text()
                      .replace("/etc/zencomp/credentials.txt", str(DOCS / "credentials.txt"))
                      .replace("tcp/0.0.0.0:7447", f"tcp/127.0.0.1:{port}"))
    endpoint = f"tcp/127.0.0.1:{port}"
    services("router", "--zenoh-config", str(config), "--listen", endpoint)
    deadline = time.monotonic() + 20
    while health("--zenoh-config", str(DOCS / "client-auth.json5"), "--connect", endpoint) \
            and time.monotonic() < deadline:
        time.sleep(0.2)
    assert health("--zenoh-config", str(DOCS / "client-auth.json5"), "--connect", endpoint) == 0
    assert health("--connect", endpoint) == 1
    wrong = tmp_path / "wrong.json5"
    wrong.write_text((DOCS / "client-auth.json5").read_text().replace("change-me", "guess"))
    assert health("--zenoh-config", str(wrong), "--connect", endpoint) == 1


def user_config(endpoint: str, user: str | None):
    """A plain zenoh client config logging in as ``user`` (password as in the docs' file)."""
    import json

    import zenoh
    conf = zenoh.Config()
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/timeout_ms", "5000")
    if user is not None:
        conf.insert_json5("transport/auth/usrpwd", json.dumps(
            {"user": user, "password": f"{user}-change-me"}))
    return conf


def test_access_control_lets_each_user_publish_only_its_own_keys(services, tmp_path) -> None:
    import threading

    import zenoh
    port = free_port()
    config = tmp_path / "router-acl.json5"
    config.write_text((DOCS / "router-acl.json5").read_text()
                      .replace("/etc/zencomp/credentials-acl.txt",
                               str(DOCS / "credentials-acl.txt"))
                      .replace("tcp/0.0.0.0:7447", f"tcp/127.0.0.1:{port}"))
    endpoint = f"tcp/127.0.0.1:{port}"
    services("router", "--zenoh-config", str(config), "--listen", endpoint)
    time.sleep(1.5)
    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def keep(sample) -> None:
        with lock:
            got.append((str(sample.key_expr), sample.payload.to_bytes()))

    attempts = [("sim", "robot/r0/sim/pose", True), ("controller", "robot/r0/sim/pose", False),
                ("controller", "robot/r0/cmd/auto", True), ("viewer", "robot/r0/cmd/teleop",
                                                              False),
                ("viewer", "robot/r0/viewer/anything", False),
                ("operator", "robot/r0/cmd/teleop", True), ("operator", "robot/r0/cmd/estop",
                                                             True),
                ("sensor", "robot/r0/lidar/scan", True), ("sensor", "robot/r0/cmd/auto", False)]
    with zenoh.open(user_config(endpoint, "viewer")) as watcher:
        sub = watcher.declare_subscriber("robot/r0/**", keep)  # a viewer may watch
        time.sleep(0.5)
        for user, key, _ in attempts:
            with zenoh.open(user_config(endpoint, user)) as session:
                time.sleep(0.3)
                session.put(key, f"{user}".encode())
                time.sleep(0.3)
        time.sleep(0.5)
        sub.undeclare()
    with lock:
        delivered = {(payload.decode(), key) for key, payload in got}
    for user, key, allowed in attempts:
        assert ((user, key) in delivered) == allowed, (user, key, allowed)
    with pytest.raises(zenoh.ZError):  # no credentials: refused
        zenoh.open(user_config(endpoint, None)).close()
