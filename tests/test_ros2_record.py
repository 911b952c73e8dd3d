"""``zencomp record --ros2``: a file in ROS 2's own MCAP profile, read back with the mcap
library's ROS 2 decoder (mcap-ros2-support), not with the writer's own library."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from services.record.mcapfile import Recorder
from shared import messages as m
from shared.world_loader import load_world


def test_a_ros2_recording_reads_back_with_the_ros2_decoder(tmp_path) -> None:
    path = tmp_path / "run.mcap"
    points = np.array([[1.0, 0.0, 0.45], [0.0, 2.0, 0.45]], dtype=np.float32)
    with Recorder(path, {}, ros2=(load_world("box1"), "/robot1")) as rec:
        for k in range(5):
            t, ns = k * 0.1, 1_000 + k
            rec.add("robot/r0/odom", m.Odometry(t=t, x=0.1 * k, y=0.0, yaw=0.2, vx=1.0, vy=0.0,
                                                wz=0.0).to_bytes(), ns)
            rec.add("robot/r0/sim/pose", m.Pose(t=t, x=1.0, y=2.0, yaw=0.0, vx=0.0, vy=0.0,
                                                wz=0.0).to_bytes(), ns)
            rec.add("robot/r0/sim/clock", m.Clock(t=t, speed=1.0).to_bytes(), ns)
        rec.add("robot/r0/lidar/scan", m.LidarScan(t=0.5, n=2, points=points, layers=3,
                                                   range_max=12.0).to_bytes(), 2_000)
        rec.add("robot/r0/odom", b"\x93garbage", 3_000)  # dropped and counted, not written
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {ch.message_encoding for ch in summary.channels.values()} == {"cdr"}
        by_topic: dict[str, list] = {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append(msg)
    assert set(by_topic) == {"/robot1/odom", "/robot1/tf", "/robot1/tf_static", "/robot1/map",
                             "/robot1/ground_truth/pose", "/robot1/clock", "/robot1/scan",
                             "/robot1/points"}
    assert len(by_topic["/robot1/tf_static"]) == len(by_topic["/robot1/map"]) == 1
    odom = by_topic["/robot1/odom"]
    assert [round(o.pose.pose.position.x, 9) for o in odom] == [0.0, 0.1, 0.2, 0.3, 0.4]
    assert odom[3].header.stamp.nanosec == 300_000_000 and odom[0].child_frame_id == "base_link"
    q = odom[0].pose.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(0.2)
    assert rec.malformed["robot/r0/odom"] == 1
