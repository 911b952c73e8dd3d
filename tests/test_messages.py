"""Wire messages: round-trips, rejection of malformed payloads, docs in sync."""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

import msgpack
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from shared import campaign_messages as cm
from shared import keys
from shared import messages as m

FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)
INTS = st.integers(min_value=0, max_value=2**63 - 1)
SIMPLE_TYPES = [m.Clock, m.Pose, m.Odometry, m.Contact, m.VelocityCommand,
                m.ControllerState, m.CoverageStats, cm.LeaseRequest, cm.TrialLease,
                cm.TrialReport, cm.TrialAck]
STRATEGIES = {"int": st.integers(min_value=0, max_value=2**63 - 1),
              "float": st.floats(allow_nan=False, allow_infinity=False, width=64),
              "str": st.text(max_size=20), "bytes": st.binary(max_size=40)}


def simple_message(cls: type[m.Message]) -> st.SearchStrategy:
    kinds = cls.field_kinds()
    fields = {f.name: STRATEGIES[kinds[f.name]] for f in dataclasses.fields(cls) if f.name != "v"}
    return st.builds(cls, **fields)


@st.composite
def scans(draw) -> m.LidarScan:
    n = draw(st.integers(0, 50))
    coords = draw(st.lists(st.floats(-100, 100, width=32), min_size=3 * n, max_size=3 * n))
    points = np.array(coords, dtype=np.float32).reshape(n, 3)
    return m.LidarScan(t=draw(FINITE), seq=draw(INTS), n=n, points=points,
                       layers=draw(st.integers(1, 128)), range_max=draw(FINITE))


@pytest.mark.parametrize("cls", SIMPLE_TYPES, ids=lambda c: c.__name__)
@given(data=st.data())
def test_round_trip_simple(cls, data) -> None:
    msg = data.draw(simple_message(cls))
    decoded = cls.from_bytes(msg.to_bytes())
    assert decoded == msg
    assert type(decoded) is cls


@given(scans())
def test_round_trip_scan(msg: m.LidarScan) -> None:
    decoded = m.LidarScan.from_bytes(msg.to_bytes())
    assert decoded == msg
    np.testing.assert_array_equal(decoded.points, msg.points)
    assert decoded.points.dtype == np.float32 and decoded.points.shape == (msg.n, 3)


def test_wire_format_is_plain_msgpack_map() -> None:
    cmd = m.VelocityCommand(t=1.5, seq=3, vx=0.2, vy=-0.1, wz=0.5)
    assert msgpack.unpackb(cmd.to_bytes()) == {"t": 1.5, "seq": 3, "v": 1, "vx": 0.2,
                                                "vy": -0.1, "wz": 0.5}


def test_integers_accepted_for_float_fields() -> None:
    payload = msgpack.packb({"t": 1, "seq": 0, "v": 1, "vx": 1, "vy": 0, "wz": 0})
    assert m.VelocityCommand.from_bytes(payload).vx == 1.0


def test_seq_and_version_may_be_omitted_by_clients() -> None:
    payload = msgpack.packb({"t": 0.0, "vx": 0.1, "vy": 0.0, "wz": 0.0})
    msg = m.VelocityCommand.from_bytes(payload)
    assert (msg.seq, msg.v) == (0, m.SCHEMA_VERSION)


GOOD = {"t": 0.0, "seq": 1, "v": 1, "vx": 0.1, "vy": 0.0, "wz": 0.0}


@pytest.mark.parametrize("payload, fragment", [
    (b"\xc1garbage", "not valid msgpack"),
    (b"", "not valid msgpack"),
    (msgpack.packb([1, 2, 3]), "must be a map"),
    (msgpack.packb({k: v for k, v in GOOD.items() if k != "vx"}), "missing field(s) vx"),
    (msgpack.packb({**GOOD, "vx": "fast"}), "'vx' must be a number"),
    (msgpack.packb({**GOOD, "vx": True}), "'vx' must be a number"),
    (msgpack.packb({**GOOD, "vx": float("nan")}), "'vx' must be finite"),
    (msgpack.packb({**GOOD, "wz": float("inf")}), "'wz' must be finite"),
    (msgpack.packb({**GOOD, "seq": 1.5}), "'seq' must be an integer"),
    (msgpack.packb({**GOOD, "v": 99}), "schema version 99"),
], ids=["garbage", "empty", "array", "missing", "string", "bool", "nan", "inf", "seq", "version"])
def test_malformed_payloads_raise_message_error(payload: bytes, fragment: str) -> None:
    with pytest.raises(m.MessageError, match=None) as info:
        m.VelocityCommand.from_bytes(payload)
    assert fragment in str(info.value)


def test_scan_point_count_must_match() -> None:
    good = m.LidarScan(t=0.0, n=2, points=np.zeros((2, 3), np.float32), layers=1,
                       range_max=12.0)
    raw = msgpack.unpackb(good.to_bytes())
    with pytest.raises(m.MessageError, match="n=3 but 2 points"):
        m.LidarScan.from_bytes(msgpack.packb({**raw, "n": 3}))
    with pytest.raises(m.MessageError, match="multiple of 12"):
        m.LidarScan.from_bytes(msgpack.packb({**raw, "points": b"\x00" * 13}))


@given(st.binary(max_size=64))
def test_any_bytes_either_decode_or_raise_message_error(payload: bytes) -> None:
    for cls in (*SIMPLE_TYPES, m.LidarScan):
        with contextlib.suppress(m.MessageError):
            cls.from_bytes(payload)


def test_docs_key_table_matches_code() -> None:
    doc = Path(__file__).resolve().parent.parent / "docs" / "keys.md"
    assert doc.read_text() == keys.key_table_markdown(), \
        "docs/keys.md is stale: regenerate with `zencomp keys --markdown > docs/keys.md`"


def test_every_topic_has_a_distinct_leaf_and_documented_fields() -> None:
    leaves = [t.leaf for t in keys.TOPICS]
    assert len(leaves) == len(set(leaves))
    for topic in keys.TOPICS:
        for name, _unit, doc in topic.message.describe():
            assert doc, f"{topic.message.__name__}.{name} has no description"


def test_topic_for_key_and_robot_ids() -> None:
    assert keys.topic_for_key("robot/r7/lidar/scan") is keys.SCAN
    assert keys.topic_for_key("robot/r7/nope") is None
    assert keys.SCAN.key("r7") == "robot/r7/lidar/scan"
    with pytest.raises(ValueError):
        keys.robot_key("r/*", "odom")


@st.composite
def images(draw) -> m.CameraImage:
    w, h = draw(st.integers(1, 8)), draw(st.integers(1, 8))
    if draw(st.booleans()):
        return m.CameraImage(t=draw(FINITE), width=w, height=h, encoding="bgr8",
                             data=draw(st.binary(min_size=w * h * 3, max_size=w * h * 3)))
    return m.CameraImage(t=draw(FINITE), width=w, height=h, encoding="jpeg",
                         data=draw(st.binary(max_size=40)))


def triples(draw, n: int) -> np.ndarray:
    coords = draw(st.lists(st.floats(-100, 100, width=32), min_size=3 * n, max_size=3 * n))
    return np.array(coords, dtype=np.float32).reshape(n, 3)


@st.composite
def localiser_messages(draw) -> m.Message:
    if draw(st.booleans()):
        return m.LocaliserFeatures(t=draw(FINITE), lines=triples(draw, 2 * draw(st.integers(0, 4))),
                                   corners=triples(draw, draw(st.integers(0, 4))),
                                   model=triples(draw, 4), pairs=triples(draw, 2))
    return m.LocaliserPose(t=draw(FINITE), x=draw(FINITE), y=draw(FINITE), yaw=draw(FINITE),
                           valid=draw(st.integers(0, 1)), ambiguous=draw(st.integers(0, 1)),
                           alternatives=triples(draw, draw(st.integers(0, 3))),
                           matches=draw(st.integers(0, 8)), max_match_error_m=draw(FINITE),
                           residual_m=draw(FINITE), solve_ms=draw(FINITE))


@given(st.one_of(images(), localiser_messages()))
def test_round_trip_image_and_localiser_messages(msg: m.Message) -> None:
    assert type(msg).from_bytes(msg.to_bytes()) == msg


def test_a_raw_image_of_the_wrong_size_is_refused() -> None:
    with pytest.raises(m.MessageError, match="bgr8 needs 12 bytes"):
        m.CameraImage(t=0.0, width=2, height=2, encoding="bgr8", data=b"\x00" * 11)


MSGPACK_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-2**63, 2**64 - 1) | st.floats() | st.text(max_size=8)
    | st.binary(max_size=40),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
        st.text(max_size=6) | st.integers(-100, 100), inner, max_size=4),
    max_leaves=12)
EVERY_TYPE = sorted({t.message for t in keys.TOPICS} | {keys.status_topic("x").message}
                    | set(SIMPLE_TYPES), key=lambda c: c.__name__)


@st.composite
def near_messages(draw) -> tuple[type[m.Message], bytes]:
    """Maps with a message's own field names and arbitrary values: the hardest garbage."""
    cls = draw(st.sampled_from(EVERY_TYPE))
    names = [f.name for f in dataclasses.fields(cls)]
    chosen = draw(st.lists(st.sampled_from(names), unique=True))
    data = {n: draw(MSGPACK_VALUES) for n in chosen}
    if draw(st.booleans()):
        data["v"] = draw(st.integers(-5, 5))
    return cls, msgpack.packb(data, use_bin_type=True)


@given(near_messages())
def test_any_msgpack_map_decodes_or_raises_only_message_error(case) -> None:
    cls, payload = case
    with contextlib.suppress(m.MessageError):
        cls.from_bytes(payload)


@given(st.sampled_from(EVERY_TYPE), MSGPACK_VALUES)
def test_any_msgpack_value_decodes_or_raises_only_message_error(cls, value) -> None:
    with contextlib.suppress(m.MessageError):
        cls.from_bytes(msgpack.packb(value, use_bin_type=True))
