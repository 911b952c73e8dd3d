"""Foxglove: the conversions, ``--foxglove`` channels read back with the file's own schemas,
and the live bridge spoken to as a Foxglove client would."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh
from mcap.reader import make_reader
from mcap.records import Schema
from mcap_protobuf.decoder import DecoderFactory
from websockets.sync.client import connect

from services.record.mcapfile import Recorder, TrialRecording
from services.trials.lockstep import run_trial
from services.trials.spec import TrialSpec
from shared import messages as m
from shared.foxglove_view import FoxgloveView
from shared.teleop_gate import TeleopLimits
from shared.world_loader import load_world
from tests.conftest import ROOT, client_config, free_port


def decoded(message):
    """A Foxglove SDK message read back through its own protobuf schema."""
    schema = type(message).get_schema()
    decode = DecoderFactory().decoder_for(schema.encoding, Schema(
        id=1, name=schema.name, encoding=schema.encoding, data=schema.data))
    return decode(message.encode())


def test_poses_become_quaternions_and_the_odom_frame_starts_with_each_run() -> None:
    view = FoxgloveView(load_world("box1"))
    pose = m.Pose(t=2.25, x=1.0, y=-2.0, yaw=2.0, vx=0.0, vy=0.0, wz=0.0, run="a")
    out = view.convert("robot/r0/sim/pose", pose)
    (topic, in_frame), (_, tf), (_, odom_tf), (tiles_topic, tiles) = [
        (k, decoded(v)) for k, v in out]
    assert tiles_topic == "/robot/r0/coverage/tiles" and len(tiles.entities[0].cubes) == 1
    assert (topic, in_frame.frame_id) == ("/robot/r0/sim/pose", "world")
    q = in_frame.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(2.0) and q.x == q.y == 0.0
    assert (in_frame.timestamp.seconds, in_frame.timestamp.nanos) == (2, 250_000_000)
    assert (tf.parent_frame_id, tf.child_frame_id) == ("world", "base_link")
    assert (odom_tf.child_frame_id, odom_tf.translation.x) == ("odom", 1.0)
    assert len(view.convert("robot/r0/sim/pose", pose)) == 2  # same run: no new odom frame
    scene = decoded(view.static()[1][1])
    world = load_world("box1")
    assert len(scene.entities[0].cubes) == len(world.walls) + len(world.boxes)


def test_foxglove_channels_decode_with_the_schemas_the_file_carries(tmp_path) -> None:
    path = tmp_path / "trial.mcap"
    with Recorder(path, {"world": "box1"}, foxglove=FoxgloveView(load_world("box1"))) as rec:
        run_trial(TrialSpec(world="box1", seed=2, duration_s=3.0), None, [TrialRecording(rec)])
    raw: dict[str, list[dict]] = {}
    decoded: dict[str, list] = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message in reader.iter_messages(log_time_order=False):
            if channel.message_encoding == "msgpack":
                raw.setdefault(channel.topic, []).append(msgpack.unpackb(message.data))
            elif channel.message_encoding == "json":
                decoded.setdefault(channel.topic, []).append(json.loads(message.data))
                assert reader.get_summary().schemas[channel.schema_id].name.startswith(
                    "zencomp."), channel.topic
        f.seek(0)
        for _, channel, _, proto in make_reader(
                f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                    topics=["/robot/r0/lidar/scan", "/robot/r0/sim/pose", "/tf", "/world",
                            "/robot/r0/coverage/tiles"],
                    log_time_order=False):
            decoded.setdefault(channel.topic, []).append(proto)
    scans, clouds = raw["robot/r0/lidar/scan"], decoded["/robot/r0/lidar/scan"]
    assert len(clouds) == len(scans) > 20
    for scan, cloud in zip(scans, clouds, strict=True):  # the same float32 x y z bytes
        assert cloud.data == scan["points"] and cloud.point_stride == 12
        assert [f.name for f in cloud.fields] == ["x", "y", "z"]
    poses, framed = raw["robot/r0/sim/pose"], decoded["/robot/r0/sim/pose"]
    for pose, proto in zip(poses, framed, strict=True):
        q = proto.pose.orientation
        assert 2 * math.atan2(q.z, q.w) == pytest.approx(pose["yaw"], abs=1e-9)
        assert proto.pose.position.x == pytest.approx(pose["x"])
    frames = {(t.parent_frame_id, t.child_frame_id) for t in decoded["/tf"]}
    assert frames == {("world", "base_link"), ("world", "odom"), ("base_link", "lidar")}
    assert len(decoded["/world"]) == 1
    # the tiles drawn are the evaluator's: its last tiles_pct of the same grid
    from services.coverage.evaluator import CoverageEvaluator
    world = load_world("box1")
    grids = CoverageEvaluator(world, world.start.pose).tiles  # the evaluator's own grid
    total = sum(g.shape[0] * g.shape[1] for g in grids)
    drawn = len(decoded["/robot/r0/coverage/tiles"][-1].entities[0].cubes)
    assert drawn == pytest.approx(raw["robot/r0/coverage/stats"][-1]["tiles_pct"] / 100 * total,
                                  abs=1.0)
    stats = decoded["/robot/r0/coverage/stats"]
    assert [s["tiles_pct"] for s in stats] == [s["tiles_pct"]
                                               for s in raw["robot/r0/coverage/stats"]]


def test_the_view_ignores_what_it_cannot_show() -> None:
    view = FoxgloveView(None)
    markers = m.ControllerMarkers(t=0.0, labels="", points=np.zeros((0, 3), "float32"),
                                  segments=np.zeros((0, 3), "float32"),
                                  image_boxes=np.zeros((0, 3), "float32"))
    assert view.convert("robot/r0/controller/markers", markers) == []
    assert [t for t, _ in view.static()] == ["/tf"]  # no world, no scene


class FoxgloveClient:
    """The Foxglove WebSocket protocol (subprotocol foxglove.sdk.v1), as much as a viewer and
    a teleop panel use."""

    def __init__(self, url: str) -> None:
        self.ws = connect(url, subprotocols=["foxglove.sdk.v1"], max_size=2**24).__enter__()
        self.channels: dict[str, dict] = {}

    def close(self) -> None:
        self.ws.__exit__(None, None, None)

    def read_advertised(self, topics: set[str], timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not topics <= set(self.channels) and time.monotonic() < deadline:
            msg = self.ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(msg, str):
                body = json.loads(msg)
                if body.get("op") == "advertise":
                    self.channels.update({c["topic"]: c for c in body["channels"]})
        assert topics <= set(self.channels), sorted(self.channels)

    def subscribe(self, topics: list[str]) -> dict[int, str]:
        subs = {i + 1: t for i, t in enumerate(topics)}
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": i, "channelId": self.channels[t]["id"]} for i, t in subs.items()]}))
        return subs

    def messages(self, count: int, timeout_s: float) -> list[tuple[int, bytes]]:
        got, deadline = [], time.monotonic() + timeout_s
        while len(got) < count and time.monotonic() < deadline:
            msg = self.ws.recv(timeout=max(0.1, deadline - time.monotonic()))
            if isinstance(msg, bytes) and msg[0] == 0x01:  # message data
                sub_id, _log_ns = struct.unpack_from("<IQ", msg, 1)
                got.append((sub_id, msg[13:]))
        return got


@pytest.mark.integration
def test_the_live_bridge_advertises_streams_and_takes_teleop(zencomp_up) -> None:
    up = zencomp_up("--world", "box1", "--behaviour", "none", "--no-viewer")
    port = free_port()
    bridge = subprocess.Popen([sys.executable, "-m", "services.foxglove", "--connect",
                               up.endpoint, "--port", str(port), "--world", "box1"], cwd=ROOT,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    poses: list[dict] = []
    lock = threading.Lock()

    def keep(sample: zenoh.Sample) -> None:
        with lock:
            poses.append(msgpack.unpackb(sample.payload.to_bytes()))

    try:
        deadline = time.monotonic() + 60
        while True:
            try:
                client = FoxgloveClient(f"ws://127.0.0.1:{port}")
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)
        client.read_advertised({"/robot/r0/sim/pose", "/robot/r0/lidar/scan",
                                "/robot/r0/sim/clock", "/tf", "/world"}, 60)
        assert client.channels["/robot/r0/lidar/scan"]["schemaName"] == "foxglove.PointCloud"
        # a JSON channel is named by its message type, as Foxglove shows it
        assert client.channels["/robot/r0/sim/clock"]["schemaName"] == "zencomp.Clock"
        subs = client.subscribe(["/robot/r0/sim/clock", "/robot/r0/lidar/scan"])
        got = client.messages(40, 60)
        clocks = [json.loads(p)["t"] for s, p in got if subs[s] == "/robot/r0/sim/clock"]
        assert len(clocks) > 10 and clocks == sorted(clocks)
        assert any(subs[s] == "/robot/r0/lidar/scan" and len(p) > 1000 for s, p in got)

        with zenoh.open(client_config(up.endpoint)) as session:
            sub = session.declare_subscriber("robot/r0/sim/pose", keep)
            client.ws.send(json.dumps({"op": "advertise", "channels": [
                {"id": 7, "topic": "/cmd_vel", "encoding": "json",
                 "schemaName": "geometry_msgs/Twist"}]}))
            twist = json.dumps({"linear": {"x": 0.4, "y": 0.0, "z": 0.0},
                                "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}).encode()

            def at_speed() -> bool:
                with lock:
                    return any(abs(p["vx"] - 0.4) < 0.02 for p in poses)

            # a Teleop panel's 10 Hz stream, until the robot drives at its speed (however
            # long a loaded machine takes to route it), then 1 s more to see it hold there
            deadline = time.monotonic() + 60
            while not at_speed() and time.monotonic() < deadline:
                client.ws.send(b"\x01" + struct.pack("<I", 7) + twist)
                time.sleep(0.1)
            for _ in range(10 if at_speed() else 0):
                client.ws.send(b"\x01" + struct.pack("<I", 7) + twist)
                time.sleep(0.1)
            client.ws.send(b"\x01" + struct.pack("<I", 7) + b"{not json")
            time.sleep(0.3)
            with lock:
                fastest = max((p["vx"] for p in poses), default=0.0)
                mark = len(poses)
            # 10 m/s and 20 rad/s, within the bus's ranges: clamped to what a page may ask
            wild = json.dumps({"linear": {"x": 10.0, "y": 0.0, "z": 0.0},
                               "angular": {"x": 0.0, "y": 0.0, "z": 20.0}}).encode()
            for _ in range(25):
                client.ws.send(b"\x01" + struct.pack("<I", 7) + wild)
                time.sleep(0.1)
            # one 100 KB subscribe message: the SDK's line per unknown channel, held back
            client.ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": 900 + i, "channelId": 100000 + i} for i in range(4000)]}))
            time.sleep(1.0)
            sub.undeclare()
        with lock:
            wild_poses = poses[mark:]
        assert fastest == pytest.approx(0.4, abs=0.02), "the teleop panel did not drive"
        limits = TeleopLimits()
        assert max(math.hypot(p["vx"], p["vy"]) for p in wild_poses) <= \
            limits.max_linear_mps + 0.02
        assert max(abs(p["wz"]) for p in wild_poses) == pytest.approx(
            limits.max_angular_radps, abs=0.05)
        client.close()
    finally:
        bridge.terminate()
        out, _ = bridge.communicate(timeout=20)
    assert bridge.returncode == 0, out
    assert "Traceback" not in out
    assert 1 <= out.count("unknown channel") <= 3, out[-3000:]


def test_the_layout_names_only_topics_the_view_makes() -> None:
    layout = json.loads((ROOT / "docs" / "foxglove-layout.json").read_text())
    panels = layout["configById"]
    named = set(panels["3D!zencomp"]["topics"])
    named |= {panels["Image!zencomp"]["imageMode"]["imageTopic"]}
    for panel in ("Plot!zencomp", "StateTransitions!zencomp"):
        named |= {p["value"].rsplit(".", 1)[0] for p in panels[panel]["paths"]}
    view = FoxgloveView(load_world("box1"))
    zeros = np.zeros((0, 3), "float32")
    samples = {
        "robot/r0/sim/pose": m.Pose(t=0.0, x=0, y=0, yaw=0, vx=0, vy=0, wz=0),
        "robot/r0/odom": m.Odometry(t=0.0, x=0, y=0, yaw=0, vx=0, vy=0, wz=0),
        "robot/r0/lidar/scan": m.LidarScan(t=0.0, n=0, layers=1, range_max=12.0,
                                           points=zeros),
        "robot/r0/localiser/pose": m.LocaliserPose(
            t=0.0, x=0, y=0, yaw=0, valid=1, ambiguous=0, alternatives=zeros, matches=0,
            max_match_error_m=0.0, residual_m=0.0, solve_ms=0.0),
        "robot/r0/localiser/features": m.LocaliserFeatures(t=0.0, lines=zeros,
                                                           corners=zeros, model=zeros,
                                                           pairs=zeros),
        "robot/r0/camera/image": m.CameraImage(t=0.0, width=1, height=1, encoding="jpeg",
                                               data=b"\xff\xd8"),
        "robot/r0/coverage/stats": m.CoverageStats(t=0.0, elapsed=0, remaining=1,
                                                   tiles_pct=0, swept_pct=0, distance_m=0,
                                                   contacts=0),
        "robot/r0/controller/state": m.ControllerState(t=0.0, state="SPIRAL", vx=0, vy=0,
                                                       wz=0),
    }
    made = {t for t, _ in view.static()}
    for key, msg in samples.items():
        made |= {t for t, _ in view.convert(key, msg)}
    assert named <= made, sorted(named - made)
    assert panels["Teleop!zencomp"]["topic"].endswith("cmd_vel")


@pytest.mark.parametrize("data", [
    b"{not json", b"[]", b'{"linear": [], "angular": {}}', b'{"linear": {"x": 1}}',
    b'{"linear": {"x": ' + b"9" * 400 + b', "y": 0}, "angular": {"z": 0}}',
    b'{"linear": {"x": 1e308, "y": 0}, "angular": {"z": 0}}',
    b'{"linear": {"x": NaN, "y": 0}, "angular": {"z": 0}}',
    b'{"linear": {"x": true, "y": 0}, "angular": {"z": 0}}',
    b"[" * 3000, b"\xff\xfe", b'{"linear": {"x": 0, "y": 0}, "angular": {"z": 0}, "p": "'
    + b"x" * 5000 + b'"}'])
def test_a_bad_twist_from_a_foxglove_client_is_malformed_never_an_exception(data) -> None:
    from services.foxglove.bridge import parse_twist
    assert parse_twist(data) is None


def test_a_twist_within_the_bus_ranges_is_taken() -> None:
    from services.foxglove.bridge import parse_twist
    assert parse_twist(b'{"linear": {"x": 1, "y": -0.5, "z": 0}, "angular": {"z": 2}}') == \
        (1.0, -0.5, 2.0)
