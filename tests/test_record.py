"""Recording and replay: MCAP files read back byte for byte, killed recorders, paced replay."""

from __future__ import annotations

import json
import signal
import statistics
import subprocess
import sys
import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st
from mcap.reader import make_reader

from services.record.bus import Remap
from services.record.mcapfile import Recorder, is_complete, read_metadata, read_records
from shared import messages as m
from shared.config import ConfigError
from tests.conftest import ROOT, client_config

POSE_KEY = "robot/r0/sim/pose"


def pose(t: float, x: float = 0.0) -> bytes:
    return m.Pose(t=t, x=x, y=0.0, yaw=0.0, vx=0.0, vy=0.0, wz=0.0, run="a").to_bytes()


@given(st.lists(st.tuples(st.sampled_from([POSE_KEY, "robot/r0/odom", "robot/r1/sim/clock"]),
                          st.floats(0.0, 1e4)), max_size=40))
def test_valid_payloads_come_back_byte_for_byte_in_order(tmp_path_factory, rows) -> None:
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    sent = []
    with Recorder(path, {"world": "box1"}) as rec:
        for i, (key, t) in enumerate(rows):
            payload = (m.Clock(t=t, speed=1.0).to_bytes() if key.endswith("clock")
                       else pose(t, x=float(i)))
            assert rec.add(key, payload, log_time_ns=1_000 + i)
            sent.append((key, payload, round(t * 1e9)))
    back = [(r.key, r.payload, r.publish_time_ns) for r in read_records(path)]
    assert back == sent
    assert is_complete(path)


def test_bad_payloads_are_counted_and_never_written(tmp_path) -> None:
    path = tmp_path / "run.mcap"
    with Recorder(path, {}) as rec:
        assert rec.add(POSE_KEY, pose(1.0), 10)
        assert not rec.add(POSE_KEY, b"\x93garbage", 11)
        assert not rec.add(POSE_KEY, msgpack.packb({"t": float("nan"), "x": 1.0}), 12)
        assert not rec.add("robot/r0/not/a/key", pose(1.0), 13)
        assert rec.add(POSE_KEY, pose(2.0), 14)
    assert [r.payload for r in read_records(path)] == [pose(1.0), pose(2.0)]
    assert (sum(rec.malformed.values()), sum(rec.unknown.values())) == (2, 1)
    meta = read_metadata(path)
    assert meta["zencomp.counts"] == {"written": "2", "malformed": "2", "unknown": "1"}
    assert meta["zencomp"]["version.mcap"]


def test_each_channel_carries_its_message_schema(tmp_path) -> None:
    path = tmp_path / "run.mcap"
    scan = m.LidarScan(t=0.5, n=1, layers=1, range_max=12.0, points=np.zeros((1, 3), "float32"))
    with Recorder(path, {}) as rec:
        rec.add(POSE_KEY, pose(0.1), 1)
        rec.add("robot/r0/lidar/scan", scan.to_bytes(), 2)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        for channel in summary.channels.values():
            schema = schemas[channel.schema_id]
            assert channel.message_encoding == "msgpack" and schema.encoding == "jsonschema"
            body = json.loads(schema.data)
            expected = m.Pose if channel.topic == POSE_KEY else m.LidarScan
            assert body["title"] == f"zencomp.{expected.__name__}"
            assert set(body["properties"]) == set(expected.field_kinds())
    assert json.loads(schemas[1].data)["properties"]["x"]["x-unit"] == "m"


def test_remaps_move_whole_prefixes_only() -> None:
    remap = Remap.parse("robot/r0=robot/r9")
    assert remap.apply("robot/r0/sim/pose") == "robot/r9/sim/pose"
    assert remap.apply("robot/r01/sim/pose") == "robot/r01/sim/pose"
    with pytest.raises(ConfigError, match="FROM=TO"):
        Remap.parse("robot/r0")


class Keeper:
    """A plain zenoh subscriber keeping (arrival time, key, payload) of everything."""

    def __init__(self, session: zenoh.Session, expr: str) -> None:
        self.lock = threading.Lock()
        self.got: list[tuple[float, str, bytes]] = []
        self.sub = session.declare_subscriber(expr, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        with self.lock:
            self.got.append((now, str(sample.key_expr), sample.payload.to_bytes()))


def zencomp(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "services", *args], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


@pytest.mark.integration
def test_a_live_run_is_recorded_whole_and_replayed_in_order_and_time(router, zencomp_up,
                                                                     tmp_path) -> None:
    out = tmp_path / "live.mcap"
    with zenoh.open(client_config(router)) as session:
        seen = Keeper(session, "robot/**")
        # no --world: the recorder learns it from the sim's clock
        recorder = zencomp("record", "-o", str(out), "--connect", router)
        try:
            time.sleep(2.0)  # both subscribed before anything is published
            up = zencomp_up("--no-router", "--zenoh-listen", router, "--world", "box1",
                            "--no-viewer", "--duration", "6", "--results",
                            str(tmp_path / "results"), listen=False)
            assert up.wait(120) == 0, up.output()
            time.sleep(1.0)
        finally:
            recorder.send_signal(signal.SIGINT)
            log, _ = recorder.communicate(timeout=30)
        seen.sub.undeclare()
    assert recorder.returncode == 0, log
    assert is_complete(out)
    info = subprocess.run([sys.executable, "-m", "services", "info", str(out)], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout
    assert "world:     box1 (named on sim/clock)" in info, info
    recorded = list(read_records(out))
    with seen.lock:
        observed = [(k, p) for _, k, p in seen.got if not k.endswith("/status")]
    stored = [(r.key, r.payload) for r in recorded if not r.key.endswith("/status")]
    for key in {k for k, _ in observed}:  # every key, every payload, byte for byte
        assert [p for k, p in stored if k == key] == [p for k, p in observed if k == key], key
    keys = {k for k, _ in stored}
    assert {"robot/r0/sim/pose", "robot/r0/lidar/scan", "robot/r0/cmd/auto",
            "robot/r0/coverage/stats"} <= keys
    assert sum(k == "robot/r0/sim/pose" for k, _ in stored) > 300  # 6 s at 60 Hz

    # replay at speed 1 into a fresh subscriber, remapped to another robot
    with zenoh.open(client_config(router)) as session:
        heard = Keeper(session, "robot/r9/**")
        time.sleep(0.5)
        replay = subprocess.run([sys.executable, "-m", "services", "replay", str(out),
                                 "--connect", router, "-k", "robot/r0/sim/**",
                                 "--remap", "robot/r0=robot/r9"], cwd=ROOT,
                                capture_output=True, text=True, timeout=120)
        time.sleep(0.5)
        heard.sub.undeclare()
    assert replay.returncode == 0, replay.stderr
    chosen = [r for r in recorded if r.key.startswith("robot/r0/sim/")]
    with heard.lock:
        got = list(heard.got)
    assert [(k, p) for _, k, p in got] == [
        (r.key.replace("robot/r0", "robot/r9", 1), r.payload) for r in chosen]
    lags = [(t - got[0][0]) - (r.log_time_ns - chosen[0].log_time_ns) / 1e9
            for (t, _, _), r in zip(got, chosen, strict=True)]
    # paced to the recorded clock: measured against the median offset, so one late first
    # delivery on a loaded machine does not shift every lag; speed 0 would be off by seconds
    offset = statistics.median(lags)
    spread = sorted(abs(x - offset) for x in lags)
    assert spread[int(0.95 * len(spread))] < 0.010, f"p95 off by {spread[-1]:.3f} s"
    assert spread[-1] < 0.100, f"replay off by {spread[-1]:.3f} s"


@pytest.mark.integration
def test_a_replay_as_fast_as_possible_loses_nothing(router, tmp_path) -> None:
    out = tmp_path / "trial.mcap"
    subprocess.run([sys.executable, "-m", "services", "trial", "--world", "box1",
                    "--duration", "60", "--record", str(out), "--out", str(tmp_path / "r")],
                   cwd=ROOT, check=True, capture_output=True, timeout=120)
    recorded = [(r.key, r.payload) for r in read_records(out)]
    assert len(recorded) > 10_000
    with zenoh.open(client_config(router)) as session:
        heard = Keeper(session, "robot/**")
        time.sleep(0.5)
        subprocess.run([sys.executable, "-m", "services", "replay", str(out), "--speed", "0",
                        "--connect", router], cwd=ROOT, check=True, capture_output=True,
                       timeout=120)
        deadline = time.monotonic() + 10
        while len(heard.got) < len(recorded) and time.monotonic() < deadline:
            time.sleep(0.1)
        heard.sub.undeclare()
    with heard.lock:
        assert [(k, p) for _, k, p in heard.got] == recorded  # all of them, in order


@pytest.mark.integration
def test_a_killed_recorder_leaves_a_file_that_reads(zencomp_up, tmp_path) -> None:
    up = zencomp_up("--world", "box1", "--behaviour", "none", "--no-viewer",
                    "--record", str(tmp_path / "up.mcap"))
    out = tmp_path / "killed.mcap"
    recorder = zencomp("record", "-o", str(out), "--connect", up.endpoint)
    time.sleep(6.0)
    recorder.kill()
    recorder.wait()
    assert not is_complete(out)
    poses = [r for r in read_records(out) if r.key == "robot/r0/sim/pose"]
    assert len(poses) > 60  # a few seconds of poses, up to the last flushed chunk
    info = subprocess.run([sys.executable, "-m", "services", "info", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    assert info.returncode == 0 and "(cut off)" in info.stdout
    assert "robot/r0/sim/pose" in info.stdout
    up.close()  # the launcher's own recorder stops on SIGTERM and closes its file
    assert is_complete(tmp_path / "up.mcap")
    keys = {r.key for r in read_records(tmp_path / "up.mcap")}
    assert {"robot/r0/sim/pose", "robot/r0/lidar/scan", "robot/r0/odom"} <= keys


def test_a_lock_step_trial_gives_the_same_file_every_time(tmp_path) -> None:
    from services.record.mcapfile import TrialRecording
    from services.trials.lockstep import run_trial
    from services.trials.spec import TrialSpec
    spec = TrialSpec(world="box1", seed=3, duration_s=5.0)
    for name in ("a", "b"):
        with Recorder(tmp_path / name / "trial.mcap", {"world": spec.world}) as rec:
            run_trial(spec, None, [TrialRecording(rec)])
    first = (tmp_path / "a" / "trial.mcap").read_bytes()
    assert first == (tmp_path / "b" / "trial.mcap").read_bytes()
    records = list(read_records(tmp_path / "a" / "trial.mcap"))
    assert sum(r.key == POSE_KEY for r in records) == 301  # 60 Hz for 5 s, and t = 0
    assert all(r.log_time_ns == r.publish_time_ns for r in records)  # sim time throughout
    assert {"robot/r0/lidar/scan", "robot/r0/cmd/auto", "robot/r0/coverage/stats"} <= \
        {r.key for r in records}


@pytest.mark.integration
def test_replaying_scans_and_odometry_into_a_fresh_localiser_gives_its_live_estimates(
        services, router, zencomp_up, tmp_path) -> None:
    live = tmp_path / "live.mcap"
    up = zencomp_up("--world", "box1", "--localiser", "--no-viewer", "--duration", "12",
                    "--results", str(tmp_path / "results"), "--record", str(live))
    assert up.wait(120) == 0, up.output()
    estimates = {}
    for rec in read_records(live):
        if rec.key == "robot/r0/localiser/pose":
            est = m.LocaliserPose.from_bytes(rec.payload)
            estimates[est.t] = (est.x, est.y, est.yaw)
    assert len(estimates) > 80  # 10 Hz for 12 s, from the start

    # the same localiser, fresh, on another router; the recording's inputs played into it
    services("localiser", "--connect", router, "--world", "box1", "--seed", "0",
             "--initial=start")
    replayed = {}
    lock = threading.Lock()

    def keep(sample: zenoh.Sample) -> None:
        est = m.LocaliserPose.from_bytes(sample.payload.to_bytes())
        with lock:
            replayed[est.t] = (est.x, est.y, est.yaw)

    with zenoh.open(client_config(router)) as session:
        sub = session.declare_subscriber("robot/r0/localiser/pose", keep)
        time.sleep(3.0)  # the localiser is up and subscribed
        subprocess.run([sys.executable, "-m", "services", "replay", str(live), "--connect",
                        router, "-k", "robot/r0/odom", "-k", "robot/r0/lidar/scan"],
                       cwd=ROOT, check=True, capture_output=True, timeout=120)
        time.sleep(1.0)
        sub.undeclare()
    common = sorted(set(estimates) & set(replayed))
    assert len(common) >= 0.95 * len(estimates), (len(common), len(estimates))
    # where the replayed estimate went the other way from the live one, say which was right
    truth = {}
    for rec in read_records(live):
        if rec.key == "robot/r0/sim/pose":
            p = m.Pose.from_bytes(rec.payload)
            truth[round(p.t, 6)] = (p.x, p.y, p.yaw)
    far = [(t, estimates[t], replayed[t], truth.get(round(t, 6))) for t in common
           if max(abs(a - b) for a, b in zip(estimates[t], replayed[t], strict=True)) >= 2e-3]
    assert not far, f"{len(far)} estimates differ; first (t, live, replayed, truth): {far[0]}"
    worst = max(max(abs(a - b) for a, b in zip(estimates[t], replayed[t], strict=True))
                for t in common)
    # the node pairs each scan with the newest odometry it holds, and which sample is the
    # newest depends on arrival timing, so the same inputs agree to well under a millimetre
    # (measured: 0.12 mm at worst), not bit for bit
    assert worst < 2e-3, f"replayed estimates differ by up to {worst}"


@pytest.mark.integration
def test_a_recording_replayed_into_the_viewer_shows_its_poses(services, router,
                                                              tmp_path) -> None:
    from websockets.sync.client import connect

    from tests.conftest import free_port
    path = tmp_path / "line.mcap"
    with Recorder(path, {"world": "box1"}) as rec:  # 4 s driving along x at 0.5 m/s, 20 Hz
        for i in range(80):
            t = i * 0.05
            rec.add(POSE_KEY, m.Pose(t=t, x=-1.0 + 0.5 * t, y=0.25, yaw=0.0, vx=0.5, vy=0.0,
                                     wz=0.0, run="r").to_bytes(), round(t * 1e9))
    port = free_port()
    services("viewer", "--connect", router, "--port", str(port), "--world", "box1")
    deadline = time.monotonic() + 30
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}/ws", open_timeout=2).__enter__()
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.3)
    try:
        replay = subprocess.Popen([sys.executable, "-m", "services", "replay", str(path),
                                   "--connect", router], cwd=ROOT)
        xs, marked_replay = [], []
        end = time.monotonic() + 15
        while time.monotonic() < end:  # frames until the replay has ended
            frame = json.loads(ws.recv(timeout=5))
            if frame.get("type") == "frame" and "pose" in frame:
                xs.append((frame["pose"]["x"], frame["pose"]["y"]))
                marked_replay.append("replay" in frame["services"])
            if replay.poll() is not None and xs:
                break
        replay.wait(timeout=30)
    finally:
        ws.__exit__(None, None, None)
    assert xs, "the viewer never showed a pose"
    assert any(marked_replay), "the page was never told that a replay plays (it says live)"
    assert all(y == pytest.approx(0.25) for _, y in xs)
    assert xs[-1][0] - xs[0][0] > 1.0  # the page saw the robot move along the recorded line
    assert xs == sorted(xs)
