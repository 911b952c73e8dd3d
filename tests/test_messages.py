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
from shared.wire import TIME_MAX_S, FieldSpec

TIMES = st.floats(0.0, TIME_MAX_S)
INTS = st.integers(min_value=0, max_value=2**63 - 1)
SIMPLE_TYPES = [m.Clock, m.Pose, m.Odometry, m.Contact, m.VelocityCommand,
                m.ControllerState, m.CoverageStats, cm.CampaignProgress, cm.TrialOutcome]


def in_range(spec: FieldSpec) -> st.SearchStrategy:
    """Any value a field of this spec must accept."""
    if spec.kind == "float":
        return st.floats(spec.lo, spec.hi, allow_nan=False, allow_infinity=False)
    if spec.kind == "int":
        return st.integers(spec.lo, spec.hi)
    if spec.kind == "str":
        return st.text(max_size=min(spec.max_len, 20))
    return st.binary(max_size=min(spec.max_len, 40))


def simple_message(cls: type[m.Message]) -> st.SearchStrategy:
    specs = cls.field_specs()
    return st.builds(cls, **{name: in_range(spec) for name, spec in specs.items()
                             if name != "v"})


@st.composite
def scans(draw) -> m.LidarScan:
    n = draw(st.integers(0, 50))
    coords = draw(st.lists(st.floats(-100, 100, width=32), min_size=3 * n, max_size=3 * n))
    points = np.array(coords, dtype=np.float32).reshape(n, 3)
    return m.LidarScan(t=draw(TIMES), seq=draw(INTS), n=n, points=points,
                       layers=draw(st.integers(1, 128)), range_max=draw(st.floats(0, 1000)))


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
    (msgpack.packb({**GOOD, "vx": float("nan")}), "'vx' = nan is outside"),
    (msgpack.packb({**GOOD, "wz": float("inf")}), "'wz' = inf is outside"),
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
        for name, _kind, _unit, _range, doc in topic.message.describe():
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
        return m.CameraImage(t=draw(TIMES), width=w, height=h, encoding="bgr8",
                             data=draw(st.binary(min_size=w * h * 3, max_size=w * h * 3)))
    return m.CameraImage(t=draw(TIMES), width=w, height=h, encoding="jpeg",
                         data=draw(st.binary(max_size=40)))


def triples(draw, n: int) -> np.ndarray:
    coords = draw(st.lists(st.floats(-100, 100, width=32), min_size=3 * n, max_size=3 * n))
    return np.array(coords, dtype=np.float32).reshape(n, 3)


@st.composite
def localiser_messages(draw) -> m.Message:
    if draw(st.booleans()):
        return m.LocaliserFeatures(t=draw(TIMES),
                                   lines=triples(draw, 2 * draw(st.integers(0, 4))),
                                   corners=triples(draw, draw(st.integers(0, 4))),
                                   model=triples(draw, 4), pairs=triples(draw, 2))
    pos, dist = st.floats(-1000, 1000), st.floats(0, 1000)
    return m.LocaliserPose(t=draw(TIMES), x=draw(pos), y=draw(pos), yaw=draw(st.floats(-6, 6)),
                           valid=draw(st.integers(0, 1)), ambiguous=draw(st.integers(0, 1)),
                           alternatives=triples(draw, draw(st.integers(0, 3))),
                           matches=draw(st.integers(0, 8)), max_match_error_m=draw(dist),
                           residual_m=draw(dist), solve_ms=draw(st.floats(0, 1e7)))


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


KEY_TABLE_TYPES = sorted({t.message for t in keys.TOPICS} | {keys.status_topic("x").message},
                         key=lambda c: c.__name__)


def test_every_field_of_the_key_table_declares_its_range() -> None:
    for cls in KEY_TABLE_TYPES:
        for name, spec in cls.field_specs().items():
            assert spec.declared, f"{cls.__name__}.{name} declares no range"
            if spec.kind in ("float", "int"):
                assert spec.lo is not None and spec.hi is not None and spec.lo <= spec.hi
                assert spec.kind == "float" or spec.lo >= -2**63 and spec.hi <= 2**63 - 1


def a_valid(cls: type[m.Message]) -> dict:
    """The wire map of one valid message of ``cls``, from the suite's own samples."""
    samples = {m.LidarScan: m.LidarScan(t=1.0, n=1, points=np.ones((1, 3), np.float32),
                                        layers=1, range_max=10.0),
               m.CameraImage: m.CameraImage(t=1.0, width=1, height=1, encoding="bgr8",
                                            data=b"abc"),
               m.ControllerMarkers: m.ControllerMarkers(
                   t=1.0, points=np.zeros((1, 3)), labels="target",
                   segments=np.zeros((2, 3)), image_boxes=np.zeros((0, 3)))}
    if cls in samples:
        return samples[cls].to_dict()
    specs = cls.field_specs()
    zeros = {"float": 0.0, "int": 0, "str": "", "bytes": b"",
             "np.ndarray": np.zeros((0, 3), np.float32)}
    return cls(**{n: zeros[s.kind] for n, s in specs.items() if n != "v"}).to_dict()


def outside(spec: FieldSpec) -> st.SearchStrategy:
    """Values just past a field's range, far past it, and beyond what a float holds."""
    if spec.kind == "float":
        return st.sampled_from([np.nextafter(spec.hi, np.inf), np.nextafter(spec.lo, -np.inf),
                                1e308, -1e308, 10**400, float("nan")]).filter(
            lambda v: not (isinstance(v, float) and spec.lo <= v <= spec.hi))
    if spec.kind == "int":
        return st.sampled_from([spec.hi + 1, spec.lo - 1, 2**64, -2**64 - 1, 10**400])
    if spec.kind == "str":
        return st.just("x" * (spec.max_len + 1))
    if spec.kind == "bytes":
        return st.just(b"\x00" * (spec.max_len + 1))
    return st.sampled_from([np.full((1, 3), np.nextafter(np.float32(spec.hi), np.float32(np.inf)),
                                    np.float32), np.full((1, 3), np.nan, np.float32)])


@st.composite
def one_field_out_of_range(draw) -> tuple[type[m.Message], str, object]:
    cls = draw(st.sampled_from(KEY_TABLE_TYPES))
    name = draw(st.sampled_from([n for n in cls.field_specs() if n != "v"]))
    return cls, name, draw(outside(cls.field_specs()[name]))


@given(one_field_out_of_range())
def test_a_value_outside_its_range_makes_the_message_malformed(case) -> None:
    cls, name, value = case
    data = a_valid(cls)
    cls(**data)  # the sample itself is valid
    data[name] = value
    with pytest.raises(m.MessageError):
        cls(**data)
    if not isinstance(value, int) or -2**63 <= value < 2**64:  # what msgpack can carry
        wire = {k: v.tobytes() if isinstance(v, np.ndarray) else v for k, v in data.items()}
        with pytest.raises(m.MessageError):
            cls.from_bytes(msgpack.packb(wire, use_bin_type=True))


@pytest.mark.parametrize("cls", KEY_TABLE_TYPES, ids=lambda c: c.__name__)
def test_every_range_boundary_is_itself_valid(cls) -> None:
    for name, spec in cls.field_specs().items():
        if spec.kind not in ("float", "int") or name == "v":
            continue
        for edge in (spec.lo, spec.hi):
            data = {**a_valid(cls), name: edge}
            try:
                cls(**data)
            except m.MessageError as exc:  # only a cross-field rule may refuse an edge
                assert name in ("n", "width", "height"), (cls.__name__, name, edge, exc)
