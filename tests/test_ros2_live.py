"""A ROS 2 client's view of a live stack: a plain Zenoh client that follows rmw_zenoh's
conventions (keys, tokens, attachment, CDR), spelled here from the pinned fixtures, finds
the bridge's node and topics, reads every topic, and drives the robot through /cmd_vel."""

from __future__ import annotations

import json
import math
import struct
import subprocess
import sys
import threading
import time
from collections import defaultdict

import msgpack
import pytest
import zenoh
import zenoh.ext
from mcap_ros2._dynamic import generate_dynamic
from rosbags.typesys import Stores, get_typestore

from shared.messages import EmergencyStop
from tests.conftest import ROOT, client_config

pytestmark = pytest.mark.integration
FIX = json.loads((ROOT / "tests" / "fixtures" / "rmw_zenoh.json").read_text())
HASH = FIX["jazzy_type_hashes"]
STORE = get_typestore(Stores.ROS2_JAZZY)
TOPICS = {  # topic -> type, as a ROS 2 user expects them
    "odom": "nav_msgs/msg/Odometry", "tf": "tf2_msgs/msg/TFMessage",
    "tf_static": "tf2_msgs/msg/TFMessage", "scan": "sensor_msgs/msg/LaserScan",
    "points": "sensor_msgs/msg/PointCloud2", "ground_truth/pose": "geometry_msgs/msg/PoseStamped",
    "localiser/pose": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "camera/image/compressed": "sensor_msgs/msg/CompressedImage",
    "map": "nav_msgs/msg/OccupancyGrid", "clock": "rosgraph_msgs/msg/Clock"}
LATCHED = {"tf_static", "map"}


def dds(ros_type: str) -> str:
    pkg, kind, name = ros_type.split("/")
    return f"{pkg}::{kind}::dds_::{name}_"


def key(topic: str, ros_type: str) -> str:
    return f"0/{topic}/{dds(ros_type)}/{HASH[ros_type]}"


def decode(ros_type: str, data: bytes):
    """mcap-ros2-support's decoder (not the bridge's serialiser)."""
    text, _ = STORE.generate_msgdef(ros_type, ros_version=2)
    return generate_dynamic(ros_type, text)[ros_type](data)


def stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def cmd_attachment(seq: int) -> bytes:
    return struct.pack("<qqB16s", seq, time.time_ns(), 16, b"test-client-gid!")


def twist(vx: float) -> bytes:
    msg = STORE.types["geometry_msgs/msg/Twist"](
        linear=STORE.types["geometry_msgs/msg/Vector3"](x=vx, y=0.0, z=0.0),
        angular=STORE.types["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0))
    return bytes(STORE.serialize_cdr(msg, "geometry_msgs/msg/Twist"))


def wait(condition, what: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.05)


def test_a_ros_2_client_sees_every_topic_and_drives_the_robot(zencomp_up) -> None:
    # the door task's sensors (LiDAR and camera), the localiser and the bridge; no controller
    router = zencomp_up("--ros2", "--task", "doors", "--behaviour", "none", "--localiser",
                        "--no-viewer", "--world", "box1").endpoint
    got: dict[str, list] = defaultdict(list)
    ours: dict[str, list] = defaultdict(list)
    lock = threading.Lock()

    def keep(topic: str):
        def on(sample: zenoh.Sample) -> None:
            att = sample.attachment.to_bytes() if sample.attachment is not None else b""
            with lock:
                got[topic].append((sample.payload.to_bytes(), att))
        return on

    def keep_ours(sample: zenoh.Sample) -> None:
        with lock:
            ours[str(sample.key_expr)].append(msgpack.unpackb(sample.payload.to_bytes()))

    with zenoh.open(client_config(router)) as session:
        def tokens() -> list[str]:
            return [str(r.ok.key_expr) for r in session.liveliness().get("@ros2_lv/0/**",
                                                                          timeout=2.0) if r.ok]
        def declared() -> bool:  # every publisher's token and both /cmd_vel subscribers'
            found = tokens()
            return sum("/MP/" in t for t in found) >= len(TOPICS) and sum(
                "/MS/%/%/zencomp_r0/%cmd_vel/" in t for t in found) >= 2
        wait(declared, "the bridge's tokens")
        found = tokens()
        nodes = [t for t in found if "/NN/" in t]
        assert len(nodes) == 1 and nodes[0].endswith("/NN/%/%/zencomp_r0"), nodes
        zid = nodes[0].split("/")[2]
        for topic, ros_type in TOPICS.items():
            qos = ":1:,1:,:,:,," if topic in LATCHED else None
            mine = [t for t in found if f"/MP/%/%/zencomp_r0/%{topic.replace('/', '%')}/" in t]
            assert len(mine) == 1 and mine[0].startswith(f"@ros2_lv/0/{zid}/0/"), (topic, found)
            assert f"/{dds(ros_type)}/{HASH[ros_type]}/" in mine[0]
            assert qos is None or mine[0].endswith("/" + qos)
        subs = [t for t in found if "/MS/%/%/zencomp_r0/%cmd_vel/" in t]
        assert sorted(s.split("/")[10] for s in subs) == sorted(
            [dds("geometry_msgs/msg/Twist"), dds("geometry_msgs/msg/TwistStamped")])

        live = [session.declare_subscriber(key(t, ty), keep(t)) for t, ty in TOPICS.items()
                if t not in LATCHED]
        mine = session.declare_subscriber("robot/r0/**", keep_ours)
        wait(lambda: len(got["localiser/pose"]) >= 5 and len(got["camera/image/compressed"]) >= 2,
             "the localiser's and the camera's topics")
        with lock:
            got.clear()
            ours.clear()
        time.sleep(3.0)  # a window of steady flow
        with lock:
            window = {t: list(v) for t, v in got.items()}
            source = {k: list(v) for k, v in ours.items()}

        # rates: every source message made its ROS 2 message (5 % slack at the window's ends)
        for topic, src in (("odom", "odom"), ("ground_truth/pose", "sim/pose"),
                           ("scan", "lidar/scan"), ("points", "lidar/scan"),
                           ("clock", "sim/clock"), ("camera/image/compressed", "camera/image"),
                           ("localiser/pose", "localiser/pose")):
            n_src = len(source[f"robot/r0/{src}"])
            assert n_src > 0 and len(window[topic]) >= 0.95 * n_src - 1, (topic, n_src,
                                                                          len(window[topic]))
        # attachments: rmw_zenoh's 33 bytes, one GID per topic, sequence numbers counting up
        for topic, samples in window.items():
            fields = [struct.unpack("<qqB16s", att) for _, att in samples]
            assert all(len(att) == 33 for _, att in samples), topic
            assert len({f[3] for f in fields}) == 1 and all(f[2] == 16 for f in fields)
            seqs = [f[0] for f in fields]
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), topic
        # frames and sim-time stamps, values against the source keys
        odom = [decode(TOPICS["odom"], p) for p, _ in window["odom"]]
        src_odom = {round(o["t"], 6): o for o in source["robot/r0/odom"]}
        for msg in odom:
            assert (msg.header.frame_id, msg.child_frame_id) == ("odom", "base_link")
            o = src_odom[round(stamp_s(msg), 6)]
            assert (msg.pose.pose.position.x, msg.pose.pose.position.y) == \
                pytest.approx((o["x"], o["y"]), abs=1e-9)
        truth = [decode(TOPICS["ground_truth/pose"], p) for p, _ in window["ground_truth/pose"]]
        assert {m.header.frame_id for m in truth} == {"map"}
        scan = decode(TOPICS["scan"], window["scan"][-1][0])
        finite = [r for r in scan.ranges if math.isfinite(r)]
        # every ray of the layer hits one of box1's walls: a reading each (none lost)
        assert scan.header.frame_id == "laser" and len(finite) >= 0.99 * len(scan.ranges)
        assert min(finite) > 0.1 and max(finite) < 6.0  # box1's walls, all round
        cloud = decode(TOPICS["points"], window["points"][-1][0])
        assert cloud.point_step == 12 and cloud.width > len(finite)
        tfs = [decode(TOPICS["tf"], p) for p, _ in window["tf"]]
        pairs = {(t.header.frame_id, t.child_frame_id) for m in tfs for t in m.transforms}
        assert pairs == {("odom", "base_link"), ("map", "odom")}
        est = decode(TOPICS["localiser/pose"], window["localiser/pose"][-1][0])
        sim = source["robot/r0/sim/pose"][-1]
        assert math.hypot(est.pose.pose.position.x - sim["x"],
                          est.pose.pose.position.y - sim["y"]) < 0.1
        image = decode(TOPICS["camera/image/compressed"], window["camera/image/compressed"][-1][0])
        assert image.format == "jpeg" and bytes(image.data[:2]) == b"\xff\xd8"

        # a late joiner gets the transient-local topics from the bridge's cache
        late = {}
        for topic in LATCHED:
            sub = zenoh.ext.declare_advanced_subscriber(
                session, key(topic, TOPICS[topic]),
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=1),
                handler=zenoh.handlers.FifoChannel(8))
            deadline = time.monotonic() + 20
            while (sample := sub.try_recv()) is None:
                assert time.monotonic() < deadline, f"no cached {topic} for a late joiner"
                time.sleep(0.05)
            late[topic] = decode(TOPICS[topic], sample.payload.to_bytes())
            sub.undeclare()
        assert {(t.header.frame_id, t.child_frame_id) for t in late["tf_static"].transforms} == \
            {("base_link", "laser"), ("base_link", "camera")}
        grid = late["map"]
        assert grid.header.frame_id == "map" and grid.info.resolution == pytest.approx(0.05)
        assert 0 < sum(v == 100 for v in grid.data) < 0.5 * len(grid.data)

        # hostile input on /cmd_vel: dropped and counted, the robot never moved by it
        cmd_key = key("cmd_vel", "geometry_msgs/msg/Twist")
        x0 = source["robot/r0/sim/pose"][-1]["x"]
        session.put(cmd_key, twist(0.5))                                   # no attachment
        session.put(cmd_key, twist(0.5), attachment=b"\x01" * 32)          # short
        session.put(cmd_key, b"\x00\x01\x00\x00\xff", attachment=cmd_attachment(1))  # bad CDR
        session.put(key("cmd_vel", "geometry_msgs/msg/Twist").replace(HASH[
            "geometry_msgs/msg/Twist"], "RIHS01_" + "0" * 64), twist(0.5),
            attachment=cmd_attachment(2))                                  # another type hash
        statuses = []
        status = session.declare_subscriber("robot/r0/ros2/status", lambda s: statuses.append(
            msgpack.unpackb(s.payload.to_bytes())))
        wait(lambda: statuses and statuses[-1]["malformed"] >= 4, "the bad commands counted")
        # then a flood of every kind of bad /cmd_vel (bench/fuzz_ros2.py, only zenoh): each
        # one counted, none relayed to cmd/teleop, no error, every token still there
        flood = subprocess.run([sys.executable, "-I", str(ROOT / "bench" / "fuzz_ros2.py"),
                                "--connect", router, "--per-kind", "200"], cwd="/",
                               capture_output=True, text=True, timeout=120)
        report = json.loads(flood.stdout)
        assert flood.returncode == 0 and report["survived"], flood.stdout[-3000:]
        assert report["bridge_counts"]["malformed"] >= report["sent"] == 2400
        with lock:
            x1 = ours["robot/r0/sim/pose"][-1]["x"]
        assert abs(x1 - x0) < 0.02

        # a good Twist drives the robot forward (+x in box1's start heading)
        for seq in range(3, 33):
            session.put(cmd_key, twist(0.4), attachment=cmd_attachment(seq))
            time.sleep(0.05)
        with lock:
            poses = [p for p in ours["robot/r0/sim/pose"]]
        moved = math.hypot(poses[-1]["x"] - poses[0]["x"], poses[-1]["y"] - poses[0]["y"])
        assert moved > 0.2 and max(p["vx"] for p in poses) > 0.3
        # 5 m/s is within the bus's range, but no remote driver may ask more than a page
        with lock:
            mark = len(ours["robot/r0/sim/pose"])
        for seq in range(100, 120):
            session.put(cmd_key, twist(5.0), attachment=cmd_attachment(seq))
            time.sleep(0.05)
        with lock:
            fast = ours["robot/r0/sim/pose"][mark:]
        assert 0.5 < max(math.hypot(p["vx"], p["vy"]) for p in fast) <= 0.82

        # the e-stop wins over /cmd_vel, as over every teleop source
        session.put("robot/r0/cmd/estop", EmergencyStop(t=0.0, engaged=1).to_bytes())
        time.sleep(1.0)  # braked to a stop
        with lock:
            mark = len(ours["robot/r0/sim/pose"])
        for seq in range(133, 153):
            session.put(cmd_key, twist(0.4), attachment=cmd_attachment(seq))
            time.sleep(0.05)
        with lock:
            held = ours["robot/r0/sim/pose"][mark:]
        assert held and max(abs(p["vx"]) for p in held) < 0.02
        for sub in (*live, mine, status):
            sub.undeclare()
