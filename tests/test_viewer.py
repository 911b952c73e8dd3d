"""The web view's cores (feed, page teleop) and its WebSocket server, without a browser."""

from __future__ import annotations

import base64
import contextlib
import json
import math
import socket
import time

import numpy as np
import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from services.viewer.feed import FeedConfig, ViewFeed, b64_points
from services.viewer.page_teleop import Command, Estop, PageTeleop
from shared import keys
from shared import messages as m
from shared.config import ConfigError
from shared.world_loader import load_world
from tests.conftest import client_config, free_port

BOX1 = load_world("box1")


def pose(t: float, x: float, y: float = 0.0, seq: int = 0) -> bytes:
    return m.Pose(t=t, x=x, y=y, yaw=0.0, vx=0.0, vy=0.0, wz=0.0).to_bytes(seq=seq)


# ---- page teleop ---------------------------------------------------------------------

def test_page_commands_are_clamped_to_the_teleop_limits() -> None:
    gate = PageTeleop()
    out = gate.handle(1, json.dumps({"op": "cmd", "vx": 9.0, "vy": -9.0, "wz": 19}), 0.0)
    assert isinstance(out, Command)
    assert (out.twist.vx, out.twist.vy, out.twist.wz) == (0.8, -0.8, 2.0)  # the fast limits
    assert gate.handle(1, '{"op": "estop", "engaged": true}', 0.0) == Estop(True)


@pytest.mark.parametrize("text", [
    "not json", "[1, 2]", '{"op": "fly"}', '{"op": "cmd", "vx": 1}',
    '{"op": "cmd", "vx": NaN, "vy": 0, "wz": 0}', '{"op": "cmd", "vx": true, "vy": 0, "wz": 0}',
    '{"op": "cmd", "vx": "1", "vy": 0, "wz": 0}', '{"op": "estop", "engaged": 1}',
    '{"op": "cmd", "vx": 0, "vy": 0, "wz": 0, "pad": "' + "x" * 600 + '"}', b"\xff\xfe",
    '{"op": "cmd", "vx": ' + "9" * 400 + ', "vy": 0, "wz": 0}',   # beyond any float
    '{"op": "cmd", "vx": 1e308, "vy": 0, "wz": 0}', '{"op": "cmd", "vx": 11, "vy": 0, "wz": 0}',
    '{"op": "cmd", "vx": 0, "vy": 0, "wz": -21}', "[" * 500, '{"op": "cmd", "vx": 1e999}'])
def test_malformed_page_messages_are_counted_and_make_nothing(text) -> None:
    gate = PageTeleop()
    assert gate.handle(1, text, 0.0) is None
    assert gate.malformed == 1 and not gate.driving


def test_a_page_that_goes_quiet_or_away_while_driving_is_stopped() -> None:
    gate = PageTeleop()
    drive = '{"op": "cmd", "vx": 0.3, "vy": 0, "wz": 0}'
    gate.handle(1, drive, 0.0)
    assert gate.tick(0.29) is None  # still within the documented 0.3 s
    stop = gate.tick(0.31)
    assert isinstance(stop, Command) and stop.twist.is_zero()
    assert gate.tick(5.0) is None  # the stop is sent once
    gate.handle(2, drive, 1.0)
    stop = gate.disconnect(2)
    assert isinstance(stop, Command) and stop.twist.is_zero()
    assert gate.disconnect(3) is None  # a page that never drove gets no stop
    gate.handle(4, drive, 2.0)
    gate.handle(4, '{"op": "cmd", "vx": 0, "vy": 0, "wz": 0}', 2.1)
    assert gate.disconnect(4) is None  # released already


# ---- feed ----------------------------------------------------------------------------

def test_feed_counts_sequence_gaps_malformed_and_unknown_keys() -> None:
    feed = ViewFeed(BOX1)
    key = keys.POSE.key("r0")
    for seq in (0, 1, 2, 5, 6):  # 3 and 4 were lost
        feed.take(key, pose(seq * 0.1, 0.0, seq=seq), now_s=seq * 0.1)
    feed.take(key, b"\x93garbage", now_s=0.7)
    feed.take("robot/r0/nobody/knows", b"", now_s=0.7)
    stats = {k["key"]: k for k in feed.frame(0.7)["keys"]}
    assert stats[key]["gaps"] == 2 and stats[key]["malformed"] == 1
    assert stats[key]["count"] == 6 and feed.unknown == 1
    feed.take(key, pose(1.0, 0.0, seq=0), now_s=1.0)  # a restarted sim counts from 0
    assert {k["key"]: k for k in feed.frame(1.0)["keys"]}[key]["gaps"] == 2


def test_feed_thins_lidar_points_and_marks_visited_tiles() -> None:
    feed = ViewFeed(BOX1, FeedConfig(points_max=100))
    pts = np.column_stack([np.linspace(0, 5, 720), np.zeros(720), np.ones(720)])
    feed.take(keys.SCAN.key("r0"), m.LidarScan(t=0.1, n=720, points=pts, layers=3,
                                                 range_max=10.0).to_bytes(), 0.0)
    for i, x in enumerate(np.arange(-4.0, 4.01, 0.01)):
        feed.take(keys.POSE.key("r0"), pose(i * 0.01, float(x), 0.1, seq=i), 0.0)
    frame = feed.frame(0.0)
    xy = np.frombuffer(base64.b64decode(frame["scan"]["xy"]), "<f4").reshape(-1, 2)
    assert len(xy) == 100 and xy[0, 0] == 0 and xy[-1, 0] == 5  # the ends survive
    grid = feed.tiles[0]
    expected = {grid.tile_of(float(x), 0.1) for x in np.arange(-4.0, 4.01, 0.01)} - {None}
    assert {(r, c) for _, r, c in frame["tiles"]} == expected
    steps = np.diff(np.array(feed.trail), axis=0)
    assert np.all(np.hypot(*steps.T) >= feed.config.trail_step_m - 1e-3)


@given(st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-5, 5)),
                min_size=1, max_size=300), st.integers(1, 400))
def test_b64_points_round_trip_keeps_at_most_the_limit(points, limit) -> None:
    arr = np.array(points, dtype="<f4")
    back = np.frombuffer(base64.b64decode(b64_points(arr, 2, limit)), "<f4").reshape(-1, 2)
    assert len(back) == min(len(arr), limit)
    assert {tuple(p) for p in back} <= {tuple(p) for p in arr[:, :2]}


def test_the_hud_shows_any_client_s_teleop_with_its_age_and_the_bus_s_stop() -> None:
    feed = ViewFeed(BOX1)
    assert "teleop" not in feed.frame(0.0)
    joystick = m.VelocityCommand(t=0.0, vx=0.4, vy=0.0, wz=-0.5)
    feed.take("robot/r0/cmd/teleop", joystick.to_bytes(), now_s=10.0)
    feed.take("robot/r0/cmd/estop", m.EmergencyStop(t=0.0, engaged=1).to_bytes(), now_s=10.1)
    frame = feed.frame(10.3)
    assert frame["teleop"] == {"vx": 0.4, "vy": 0.0, "wz": -0.5, "age_s": 0.3}
    assert frame["estop"] is True


def test_feed_config_is_validated() -> None:
    with pytest.raises(ConfigError, match="rate_hz"):
        FeedConfig(rate_hz=0)


# ---- the server, with real processes ----------------------------------------------------

@pytest.fixture
def viewer(services, router):
    common = ("--connect", router, "--world", "box1")
    services("sim", *common)
    services("lidar", *common)
    for _ in range(3):  # a free port can be taken again before the viewer binds it
        port = free_port()
        server = services("viewer", *common, "--port", str(port))
        url = f"ws://127.0.0.1:{port}/ws"
        deadline = time.monotonic() + 60
        while server.alive():
            try:
                with connect(url, open_timeout=5) as ws:
                    ws.recv(timeout=10)
                return router, url
            except OSError:
                assert time.monotonic() < deadline, server.output()[-3000:]
                time.sleep(0.2)
    raise AssertionError(f"the viewer did not stay up on three ports:\n{server.output()}")


def frames_of(ws, n: int, timeout_s: float = 20.0) -> list[dict]:
    out: list[dict] = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n:
        msg = json.loads(ws.recv(timeout=max(0.01, deadline - time.monotonic())))
        if msg["type"] == "frame":
            out.append(msg)
    return out


@pytest.mark.integration
def test_ten_pages_and_a_page_that_never_reads_all_keep_the_feed(viewer) -> None:
    _, url = viewer
    stuck = socket.create_connection(("127.0.0.1", int(url.split(":")[2].split("/")[0])))
    stuck.sendall(b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                  b"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                  b"Sec-WebSocket-Version: 13\r\n\r\n")  # and never reads a byte
    with contextlib.ExitStack() as stack:
        stack.callback(stuck.close)
        pages = [stack.enter_context(connect(url, max_size=2**22, close_timeout=1))
                 for _ in range(10)]
        time.sleep(3.0)  # the stuck page's buffers fill meanwhile
        for ws in pages:
            got = frames_of(ws, 6)
            assert got[-1]["t"] > got[0]["t"]  # live, not a stale backlog
            assert "scan" in got[-1] and got[-1]["scan"]["n"] > 100
        assert got[-1]["viewer"]["pages"] >= 11


@pytest.mark.integration
def test_page_commands_reach_the_bus_and_a_closed_page_stops(viewer) -> None:
    router, url = viewer
    seen: list[m.VelocityCommand] = []
    with zenoh.open(client_config(router)) as session:
        sub = session.declare_subscriber(keys.CMD_TELEOP.key("r0"), lambda s: seen.append(
            m.VelocityCommand.from_bytes(s.payload.to_bytes())))
        time.sleep(0.5)
        with connect(url, max_size=2**22) as ws:
            for text in ("garbage", '{"op": "cmd"}', "[]"):
                ws.send(text)
            ws.send(json.dumps({"op": "cmd", "vx": 5.0, "vy": 0.0, "wz": 0.0}))
            deadline = time.monotonic() + 5
            while not seen and time.monotonic() < deadline:
                time.sleep(0.05)
            assert seen and seen[0].vx == pytest.approx(0.8)  # clamped to the fast limit
        deadline = time.monotonic() + 5
        while len(seen) < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        sub.undeclare()
    assert len(seen) == 2 and math.hypot(seen[1].vx, seen[1].vy) == 0 and seen[1].wz == 0
    with connect(url, max_size=2**22) as probe:
        assert frames_of(probe, 1)[0]["viewer"]["page_malformed"] == 3


@pytest.mark.integration
def test_another_sites_page_may_not_open_the_feed(viewer) -> None:
    _, url = viewer
    with pytest.raises(InvalidStatus, match="403"):
        connect(url, origin="http://evil.example")
    host = url.split("/")[2]
    with connect(url, origin=f"http://{host}") as ws:  # the page's own origin
        assert json.loads(ws.recv(timeout=10))["type"] == "hello"
    with connect(url.replace("127.0.0.1", "localhost"), origin=f"http://{host}") as ws:
        assert json.loads(ws.recv(timeout=10))["type"] == "hello"


def rebound(url: str, name: str, origin: bool = True):
    """A WebSocket to the viewer's port that names ``name`` in Host (and Origin), as a page
    of a site whose name was rebound to 127.0.0.1 would."""
    port = int(url.split(":")[2].split("/")[0])
    sock = socket.create_connection(("127.0.0.1", port))
    return connect(f"ws://{name}:{port}/ws", sock=sock, max_size=2**22,
                   origin=f"http://{name}:{port}" if origin else None)


def http_status(url: str, host: str) -> int:
    port = int(url.split(":")[2].split("/")[0])
    with socket.create_connection(("127.0.0.1", port)) as sock:
        sock.sendall(f"GET / HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n".encode())
        return int(sock.recv(64).split()[1])


@pytest.mark.integration
def test_a_rebound_name_gets_403_whatever_its_headers_say(viewer) -> None:
    _, url = viewer
    for origin in (True, False):  # matching Host and Origin, or Host alone
        with pytest.raises(InvalidStatus, match="403"):
            rebound(url, "evil.example", origin)
    port = url.split(":")[2].split("/")[0]
    assert http_status(url, f"evil.example:{port}") == 403  # the page itself too
    assert http_status(url, f"127.0.0.1:{port}") == 200
    assert http_status(url, "[::1]") == 200
    with rebound(url, "127.0.0.1") as ws:
        assert json.loads(ws.recv(timeout=10))["type"] == "hello"


@pytest.mark.integration
def test_a_name_given_with_allowed_host_is_served(router, services) -> None:
    port = free_port()
    services("viewer", "--connect", router, "--world", "box1", "--port", str(port),
             "--allowed-host", "robot.lab")
    url = f"ws://127.0.0.1:{port}/ws"
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:
        with contextlib.suppress(OSError):
            socket.create_connection(("127.0.0.1", port)).close()
            break
        time.sleep(0.1)
    with rebound(url, "robot.lab") as ws:
        assert json.loads(ws.recv(timeout=10))["type"] == "hello"
    with pytest.raises(InvalidStatus, match="403"):
        rebound(url, "robot.lab.evil.example")


@pytest.mark.integration
def test_an_absurd_number_from_a_page_is_malformed_and_the_page_stays(viewer) -> None:
    _, url = viewer
    with connect(url, max_size=2**22) as ws:
        ws.send('{"op": "cmd", "vx": ' + "9" * 400 + ', "vy": 0, "wz": 0}')
        ws.send(b"\x00\xff" * 100)  # a binary frame
        ws.send("[" * 500)
        ws.send(json.dumps({"op": "cmd", "vx": 0.0, "vy": 0.0, "wz": 0.0}))
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            frame = json.loads(ws.recv(timeout=10))
            if frame["type"] == "frame" and frame["viewer"]["page_malformed"] >= 3:
                break
        assert frame["viewer"]["page_malformed"] == 3


@pytest.mark.integration
def test_the_viewer_reports_its_status_like_every_service(viewer) -> None:
    router, _ = viewer
    got: list[m.ServiceStatus] = []
    with zenoh.open(client_config(router)) as session:
        sub = session.declare_subscriber("robot/r0/viewer/status", lambda s: got.append(
            m.ServiceStatus.from_bytes(s.payload.to_bytes())))
        deadline = time.monotonic() + 10
        while len(got) < 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        sub.undeclare()
    assert len(got) >= 2 and got[-1].service == "viewer"
    assert got[-1].received > got[0].received > 0
    assert json.loads(got[-1].inputs)["sim/pose"] > 0


# ---- host gate -----------------------------------------------------------------------

@pytest.mark.parametrize("host, origin, allowed", [
    ("127.0.0.1:8080", None, True), ("localhost:8080", "http://localhost:8080", True),
    ("[::1]:8080", "http://[::1]:8080", True), ("127.3.4.5", None, True),
    ("app.localhost:8080", None, True), ("LOCALHOST", None, True),
    ("evil.example:8080", "http://evil.example:8080", False),
    ("evil.example:8080", None, False), ("127.0.0.1:8080", "http://evil.example", False),
    ("127.0.0.1:8080", "null", False), ("127.0.0.1:8080", "file://", False),
    ("10.1.2.3:8080", None, False), (None, None, False), ("", None, False),
    ("localhost.evil.example", None, False), ("127.0.0.1@evil.example", None, False),
    ("robot.lab:8080", "https://robot.lab:8080", True),
])
def test_the_host_gate_answers_loopback_and_allowed_names_only(host, origin, allowed) -> None:
    from services.viewer.hosts import HostGate
    assert HostGate("127.0.0.1", ("robot.lab",)).allows(host, origin) is allowed


def test_bound_to_every_interface_any_ip_literal_passes_but_no_other_name() -> None:
    from services.viewer.hosts import HostGate
    gate = HostGate("0.0.0.0")
    assert gate.allows("10.1.2.3:8080", "http://10.1.2.3:8080")
    assert not gate.allows("evil.example", None)
    assert HostGate("127.0.0.1", ("*",)).allows("evil.example", "http://evil.example")


@given(st.text(max_size=40))
def test_the_host_gate_never_raises(text) -> None:
    from services.viewer.hosts import HostGate
    gate = HostGate()
    assert gate.allows(text, text) in (True, False)
    assert gate.allows(text, None) in (True, False)


def raw_status(port: int, request: bytes) -> int:
    """The status code the viewer answers a hand-made request with."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(request)
        head = sock.recv(64)
    return int(head.split()[1])


@pytest.mark.integration
def test_bad_requests_get_400_and_a_throttled_line_never_a_traceback(services, router) -> None:
    port = free_port()
    server = services("viewer", "--connect", router, "--port", str(port))
    good = b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close\r\n\r\n"
    deadline = time.monotonic() + 60
    while True:
        try:
            assert raw_status(port, good) == 200
            break
        except OSError:
            assert time.monotonic() < deadline and server.alive(), server.output()[-3000:]
            time.sleep(0.2)
    bad = [b"GET /a\x00b HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
           b"GET /index.html\x1b[2J HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
           b"GET /" + b"x" * 300 + b" HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
           b"GET /a/" + b"y" * 256 + b"/b HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
           b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nHost: evil.example\r\n\r\n",
           b"GET / HTTP/1.1\r\nOrigin: http://127.0.0.1\r\n\r\n",  # no Host at all
           b"GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nOrigin: http://127.0.0.1\r\n"
           b"Origin: http://evil.example\r\nConnection: Upgrade\r\nUpgrade: websocket\r\n\r\n"]
    for _ in range(40):  # 280 bad requests in a row
        assert [raw_status(port, request) for request in bad] == [400] * len(bad)
    assert raw_status(port, good) == 200
    assert raw_status(port, b"GET /" + b"z" * 255 + b" HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n") \
        == 404  # a part a file system can hold: not found, as any missing file
    out = server.output()
    assert "Traceback" not in out and " 500 " not in out
    assert 1 <= out.count("refused a request") <= 2, out[-3000:]
