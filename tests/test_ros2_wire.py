"""ROS 2 on the wire, byte for byte: rmw_zenoh's keys, tokens, QoS strings, attachments and
type hashes against what rmw_zenoh documents and publishes, and every message's CDR read
back by a second, independent decoder (mcap-ros2-support's)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic

from shared import keys
from shared import messages as m
from shared.config import ConfigError
from shared.ros2 import convert as c
from shared.ros2.attachment import Attachment, AttachmentError, gid_of
from shared.ros2.names import (
    DEFAULT_QOS,
    LATCHED_QOS,
    SENSOR_QOS,
    SUBSCRIPTION,
    NodeName,
    Qos,
    check_namespace,
    data_key,
    fully_qualified,
)
from tests.conftest import ROOT

FIX = json.loads((ROOT / "tests" / "fixtures" / "rmw_zenoh.json").read_text())
STRING = "std_msgs/msg/String"


def test_data_keys_are_rmw_zenohs() -> None:
    h = FIX["jazzy_type_hashes"][STRING]
    assert data_key(0, "/chatter", STRING, h) == FIX["design_data_key"]
    assert data_key(0, fully_qualified("/robot1", "chatter"), STRING, h) == \
        FIX["design_namespaced_key"]


def test_tokens_are_rmw_zenohs() -> None:
    h = FIX["jazzy_type_hashes"][STRING]
    listener = NodeName(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener")
    assert listener.token() == FIX["design_node_token"]
    assert listener.endpoint_token(10, SUBSCRIPTION, "/chatter", STRING, h, DEFAULT_QOS) == \
        FIX["design_subscription_token"]
    static = NodeName(87, "35014fbe89d585c32f08f47d73e62323", 0, "/",
                      "static_transform_publisher_QjRTOJWJVsBx8onc")
    assert static.endpoint_token(11, "MP", "/tf_static", "tf2_msgs/msg/TFMessage",
                                 FIX["jazzy_type_hashes"]["tf2_msgs/msg/TFMessage"],
                                 LATCHED_QOS) == FIX["captured_tf_static_token"]
    spaced = NodeName(0, "z", 3, "/robot1", "drive")
    assert spaced.token() == "@ros2_lv/0/z/3/3/NN/%/%robot1/drive"


@pytest.mark.parametrize(("qos", "text"), [
    (DEFAULT_QOS, "::,10:,:,:,,"), (SENSOR_QOS, "2::,5:,:,:,,"), (LATCHED_QOS, ":1:,1:,:,:,,"),
    (Qos(depth=42), "::,:,:,:,,"), (Qos(depth=7), "::,7:,:,:,,"),
])
def test_qos_strings_leave_rmw_zenohs_defaults_empty(qos, text) -> None:
    assert qos.token() == text


def test_the_attachment_is_the_one_a_ros_2_talker_sent() -> None:
    captured = bytes.fromhex(FIX["captured_talker_attachment"])
    gid = gid_of(FIX["captured_talker_token"])  # XXH3-128 of the token, as rmw_zenoh makes it
    ours = Attachment(3, 1794873813091001820, gid).to_bytes()
    assert ours == captured and len(ours) == 33
    assert Attachment.from_bytes(captured) == Attachment(3, 1794873813091001820, gid)
    for bad in (captured[:-1], captured + b"\0", captured[:16] + b"\x0f" + captured[17:], b""):
        with pytest.raises(AttachmentError):
            Attachment.from_bytes(bad)


def test_type_hashes_are_ros_2_jazzys() -> None:
    for ros_type, published in FIX["jazzy_type_hashes"].items():
        assert c.type_hash(ros_type) == published, ros_type


def test_a_string_serialises_as_a_ros_2_talker_sent_it() -> None:
    msg = c.store().types[STRING](data="Hello World: 3")
    assert c.to_cdr(msg, STRING).hex() == FIX["captured_hello_world_3_cdr"]


def second_decoder(ros_type: str, data: bytes):
    """mcap-ros2-support's decoder, built from the ROS 2 message definition text."""
    text, _ = c.store().generate_msgdef(ros_type, ros_version=2)
    return generate_dynamic(ros_type, text)[ros_type](data)


POINTS = np.array([[1.0, 0.0, 0.45], [0.0, 2.0, 0.45], [-3.0, -0.1, 0.45],
                   [1.0, 0.0, 0.6]], dtype=np.float32)
SHAPE = c.ScanShape(mount_z_m=0.45, elevation_rad=0.0, tolerance_rad=0.05, bins=360,
                    range_min_m=0.1, range_max_m=12.0)


def test_every_bridged_message_reads_back_through_the_second_decoder() -> None:
    odom = m.Odometry(t=12.25, x=1.0, y=-2.0, yaw=0.5, vx=0.3, vy=-0.1, wz=0.2)
    scan = m.LidarScan(t=3.1, n=len(POINTS), points=POINTS, layers=3, range_max=12.0)
    est = m.LocaliserPose(t=4.0, x=1.0, y=2.0, yaw=-1.0, valid=1, ambiguous=0,
                          alternatives=np.zeros((0, 3), np.float32), matches=4,
                          max_match_error_m=0.01, residual_m=0.005, solve_ms=1.0)
    cases = {
        "nav_msgs/msg/Odometry": c.odometry(odom),
        "geometry_msgs/msg/PoseStamped": c.ground_truth(
            m.Pose(t=2.0, x=1.0, y=2.0, yaw=3.0, vx=0, vy=0, wz=0)),
        "geometry_msgs/msg/PoseWithCovarianceStamped": c.estimate(est, 0.05, 0.02),
        "tf2_msgs/msg/TFMessage": c.tf_message([c.transform(1.0, "odom", "base_link", 1, 2, 3)]),
        "sensor_msgs/msg/LaserScan": c.laser_scan(scan, SHAPE, 0.1),
        "sensor_msgs/msg/PointCloud2": c.point_cloud(scan),
        "sensor_msgs/msg/CompressedImage": c.compressed_image(5.0, b"\xff\xd8jpeg\xff\xd9"),
        "nav_msgs/msg/OccupancyGrid": c.occupancy_grid(np.eye(3, 4, dtype=bool), 0.05,
                                                        (-1.0, -2.0)),
        "rosgraph_msgs/msg/Clock": c.clock(7.5),
    }
    for ros_type, msg in cases.items():
        data = c.to_cdr(msg, ros_type)
        assert data[:4] == b"\x00\x01\x00\x00"
        other = second_decoder(ros_type, data)
        if hasattr(other, "header"):
            assert other.header.stamp.sec + other.header.stamp.nanosec * 1e-9 == \
                pytest.approx(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            assert other.header.frame_id == msg.header.frame_id
    decoded = second_decoder("nav_msgs/msg/Odometry", c.to_cdr(c.odometry(odom),
                                                               "nav_msgs/msg/Odometry"))
    assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (12, 250_000_000)
    assert decoded.child_frame_id == "base_link"
    q = decoded.pose.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(0.5)
    assert decoded.twist.twist.linear.y == pytest.approx(-0.1)
    grid = second_decoder("nav_msgs/msg/OccupancyGrid", c.to_cdr(
        cases["nav_msgs/msg/OccupancyGrid"], "nav_msgs/msg/OccupancyGrid"))
    assert (grid.info.width, grid.info.height) == (4, 3)
    assert list(grid.data[:5]) == [100, 0, 0, 0, 0]


def test_the_scan_is_the_horizontal_layer_binned_from_minus_pi() -> None:
    scan = m.LidarScan(t=3.1, n=len(POINTS), points=POINTS, layers=3, range_max=12.0)
    ls = c.laser_scan(scan, SHAPE, 0.1)
    r = np.asarray(ls.ranges)
    assert np.isfinite(r).sum() == 3            # the point 0.15 m above the layer is left out
    assert r[180] == pytest.approx(1.0)        # straight ahead: bin of azimuth 0
    assert r[270] == pytest.approx(2.0)        # left: +pi/2
    assert r[2] == pytest.approx(math.hypot(3.0, 0.1), rel=1e-6)  # behind, 0.033 rad past -pi


def test_map_to_odom_puts_the_robot_at_the_estimate() -> None:
    odom = m.Odometry(t=1.0, x=2.0, y=1.0, yaw=0.7, vx=0, vy=0, wz=0)
    est = m.LocaliserPose(t=1.0, x=-1.0, y=3.0, yaw=2.0, valid=1, ambiguous=0,
                          alternatives=np.zeros((0, 3), np.float32), matches=1,
                          max_match_error_m=0.0, residual_m=0.0, solve_ms=0.0)
    x, y, yaw = c.map_to_odom(est, odom)
    # compose map_T_odom with odom_T_base: the estimate again
    bx = x + math.cos(yaw) * odom.x - math.sin(yaw) * odom.y
    by = y + math.sin(yaw) * odom.x + math.cos(yaw) * odom.y
    assert (bx, by) == pytest.approx((est.x, est.y))
    assert math.remainder(yaw + odom.yaw - est.yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_namespaces_are_checked() -> None:
    assert check_namespace("/") == "/" and check_namespace("/robot1/") == "/robot1"
    for bad in ("robot1", "/1robot", "/a b", "/a//b"):
        with pytest.raises(ConfigError):
            check_namespace(bad)


def test_node_names_hold_one_token_chunk_whatever_the_robot_id() -> None:
    """A ``/`` or ``%`` in a node name would split or unmangle its token's chunk, so
    rmw_zenoh would drop the token: names are checked, and a robot id's other characters
    become ``_`` in the default name."""
    from shared.ros2.names import check_node_name, node_name_for
    assert node_name_for("r0") == "zencomp_r0" and node_name_for("r-1.b%") == "zencomp_r_1_b_"
    for bad in ("", "1node", "a/b", "a%b", "a-b", "nödé"):
        with pytest.raises(ConfigError):
            check_node_name(bad)
    token = NodeName(0, "aa" * 16, 0, "/", node_name_for("x/y.z")).token()
    assert len(token.split("/")) == len(FIX["design_node_token"].split("/"))


def test_the_scan_has_one_reading_per_ray_of_the_lidar_in_its_order() -> None:
    """On the LiDAR model's own scan: each reading is the horizontal layer's ray at that
    azimuth, its range measured from the sensor (not from base_link)."""
    from services.lidar.model import LidarConfig, LidarModel
    from services.ros2.__main__ import mounts
    from shared.world_loader import load_world

    world, cfg = load_world("box1"), LidarConfig()
    with LidarModel(world, cfg, seed=1) as lidar:
        pts = lidar.scan(world.start.pose)
    scan = m.LidarScan(t=0.0, n=len(pts), points=pts, layers=cfg.layers,
                       range_max=cfg.range_max_m)
    ls = c.laser_scan(scan, mounts().scan_shape(), 0.1)
    rel = pts - (cfg.mount_x_m, 0.0, cfg.mount_z_m)
    planar = np.hypot(rel[:, 0], rel[:, 1])
    layer = np.abs(np.arctan2(rel[:, 2], planar)) < 0.05  # the horizontal layer's hits
    assert layer.sum() == cfg.horizontal_samples == len(ls.ranges)  # box1: every ray hits
    az = np.arctan2(rel[layer, 1], rel[layer, 0])
    reading = np.round((az - ls.angle_min) / ls.angle_increment)
    # each hit lies on its reading's azimuth (to float32 rounding), one hit per reading
    assert np.allclose(reading * ls.angle_increment + ls.angle_min, az, atol=1e-5) or \
        np.allclose(np.angle(np.exp(1j * (reading * ls.angle_increment + ls.angle_min - az))),
                    0.0, atol=1e-5)
    index = reading.astype(int) % len(ls.ranges)
    assert sorted(index) == list(range(len(ls.ranges)))
    assert np.allclose(np.asarray(ls.ranges)[index], planar[layer], atol=1e-5)


def test_map_to_odom_pairs_the_estimate_with_the_odometry_of_its_own_time() -> None:
    from services.ros2.__main__ import mounts
    from shared.ros2.topics import TF, BridgeConfig, Translator

    tr = Translator(BridgeConfig(), mounts())
    for k in range(10):  # driving along x at 1 m/s, odometry at 10 Hz
        tr.take(keys.ODOM, m.Odometry(t=k * 0.1, x=k * 0.1, y=0.0, yaw=0.0, vx=1.0, vy=0.0,
                                      wz=0.0))
    # an estimate of the scan at t = 0.5 arrives late (the odometry is at 0.9 by now)
    est = m.LocaliserPose(t=0.5, x=2.5, y=1.0, yaw=0.0, valid=1, ambiguous=0,
                          alternatives=np.zeros((0, 3), np.float32), matches=4,
                          max_match_error_m=0.0, residual_m=0.0, solve_ms=0.0)
    (tf,) = [msg for topic, msg in tr.take(keys.LOCALISER_POSE, est) if topic is TF]
    move = tf.transforms[0].transform.translation
    assert (move.x, move.y) == pytest.approx((2.0, 1.0))  # 2.5 - 0.5, not 2.5 - 0.9
    # stamped ahead of its estimate, as AMCL does: map-frame lookups up to that time need
    # not wait for the next estimate (an estimate as late as this one still leaves a gap)
    stamp = tf.transforms[0].header.stamp
    assert stamp.sec + stamp.nanosec * 1e-9 == pytest.approx(0.5 + BridgeConfig().map_tf_ahead_s)


RVIZ_TYPES = {  # RViz 2's display classes and the one message type each shows
    "rviz_default_plugins/Map": "nav_msgs/msg/OccupancyGrid",
    "rviz_default_plugins/LaserScan": "sensor_msgs/msg/LaserScan",
    "rviz_default_plugins/PointCloud2": "sensor_msgs/msg/PointCloud2",
    "rviz_default_plugins/Odometry": "nav_msgs/msg/Odometry",
    "rviz_default_plugins/Pose": "geometry_msgs/msg/PoseStamped",
    "rviz_default_plugins/PoseWithCovariance": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "rviz_default_plugins/Image": "sensor_msgs/msg/CompressedImage",  # image_transport
}


def test_the_saved_rviz_config_subscribes_to_what_the_bridge_publishes_with_matching_qos():
    """Each display is of a topic and type the bridge publishes, with the QoS a ROS 2 user
    would pick for it: no stricter than the publisher's (rmw_zenoh matches any QoS, but
    on DDS a reliable reader of a best-effort writer gets nothing), and /map's
    transient local, or a late RViz never asks for the cached map."""
    import yaml

    from shared.ros2.names import BEST_EFFORT, RELIABLE, TRANSIENT_LOCAL, VOLATILE
    from shared.ros2.topics import PUBLISHED

    config = yaml.safe_load((ROOT / "docs" / "rviz" / "zencomp.rviz").read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] in (c.MAP, c.ODOM)
    by_name = {"/" + t.name: t for t in PUBLISHED}
    shown = set()
    for display in manager["Displays"]:
        if "Topic" not in display:
            continue
        topic = by_name[display["Topic"]["Value"]]
        assert RVIZ_TYPES[display["Class"]] == topic.ros_type, display["Name"]
        reliability = {"Reliable": RELIABLE, "Best Effort": BEST_EFFORT}[
            display["Topic"]["Reliability Policy"]]
        durability = {"Transient Local": TRANSIENT_LOCAL, "Volatile": VOLATILE}[
            display["Topic"]["Durability Policy"]]
        assert reliability == BEST_EFFORT or topic.qos.reliability == RELIABLE, topic.name
        assert durability == VOLATILE or topic.qos.durability == TRANSIENT_LOCAL, topic.name
        if topic.qos.durability == TRANSIENT_LOCAL:
            assert durability == TRANSIENT_LOCAL, f"{topic.name}: a late RViz gets no map"
        shown.add(topic.name)
    assert {"map", "scan", "points", "odom", "ground_truth/pose", "localiser/pose",
            "camera/image/compressed"} <= shown
