"""The LiDAR localiser: lines, corners, solves, consensus, symmetry, trials and live."""

from __future__ import annotations

import json
import math
import re
import threading
import time

import msgpack
import numpy as np
import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from services.localiser.corners import CornerConfig, measured_corners, room_corners, to_robot_frame
from services.localiser.localiser import PRESETS, Localiser
from services.localiser.solve import associate, consensus, solve_linear, solve_rigid
from services.perception.lines import LineConfig, extract_lines
from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import TrialSpec
from shared.geometry import Pose2D, wrap_angle
from shared.world_loader import load_world
from tests.conftest import client_config, free_port

ROOM = load_world("simple").rooms


def room_scan(pose: Pose2D, noise_m: float = 0.005, n: int = 720, seed: int = 0
              ) -> np.ndarray:
    """Points on the walls of the 10 x 5 m room seen from ``pose`` (robot frame, z = 0.3)."""
    rng = np.random.default_rng(seed)
    bearings = np.linspace(-math.pi, math.pi, n, endpoint=False)
    dirs = np.column_stack([np.cos(bearings + pose.yaw), np.sin(bearings + pose.yaw)])
    with np.errstate(divide="ignore"):
        tx = np.where(dirs[:, 0] > 0, 5 - pose.x, -5 - pose.x) / dirs[:, 0]
        ty = np.where(dirs[:, 1] > 0, 2.5 - pose.y, -2.5 - pose.y) / dirs[:, 1]
    r = np.minimum(np.abs(tx), np.abs(ty)) + rng.normal(0, noise_m, n)
    local = np.column_stack([r * np.cos(bearings), r * np.sin(bearings), np.full(n, 0.3)])
    return local


def test_lines_of_two_walls_are_recovered() -> None:
    rng = np.random.default_rng(1)
    xs = np.linspace(-2, 2, 200)
    wall_a = np.column_stack([xs, 1.5 + 0.01 * rng.standard_normal(200)])
    wall_b = np.column_stack([3.0 + 0.01 * rng.standard_normal(120), np.linspace(-1, 1.4, 120)])
    lines = extract_lines(np.vstack([wall_a, wall_b]), LineConfig(), np.random.default_rng(0))
    assert len(lines) == 2
    a, b = sorted(lines, key=lambda s: -s.length_m)
    assert abs(a.direction[1]) < math.sin(math.radians(1))     # horizontal
    assert abs(a.centre[1] - 1.5) < 0.01 and a.length_m == pytest.approx(4.0, abs=0.05)
    assert abs(b.direction[0]) < math.sin(math.radians(1))     # vertical
    assert abs(b.centre[0] - 3.0) < 0.01


@pytest.mark.parametrize("rule", ["original", "paper"])
def test_corners_of_a_known_room_from_a_synthetic_scan(rule: str) -> None:
    pose = Pose2D(1.0, -0.5, 0.4)
    lines = extract_lines(room_scan(pose)[:, :2], LineConfig(), np.random.default_rng(0))
    found = measured_corners(lines, CornerConfig(rule=rule, segment_margin_m=0.5))
    truth = to_robot_frame(room_corners(ROOM), pose)
    nearest = np.linalg.norm(found[:, None] - truth[None], axis=2).min(axis=1)
    assert len(found) >= 3 and np.all(nearest < 0.03), (found, truth)


poses = st.builds(Pose2D, st.floats(-3, 3), st.floats(-3, 3), st.floats(-3.1, 3.1))


@given(poses, st.integers(0, 10_000))
def test_rigid_solve_recovers_a_known_transform_exactly(delta: Pose2D, seed: int) -> None:
    m = np.random.default_rng(seed).uniform(-5, 5, (4, 2))
    got = solve_rigid(m, delta.transform_points(m))
    assert got.x == pytest.approx(delta.x, abs=1e-9)
    assert got.y == pytest.approx(delta.y, abs=1e-9)
    assert abs(wrap_angle(got.yaw - delta.yaw)) < 1e-9


@pytest.mark.parametrize("normal_equations", [False, True])
def test_linearised_solve_converges_on_small_errors(normal_equations: bool) -> None:
    m = np.array([[4.0, 2.0], [-4.0, 2.5], [-3.5, -2.0], [4.5, -2.5]])
    truth = Pose2D(0.08, -0.05, 0.06)
    n = truth.transform_points(m)
    estimate = Pose2D()
    for _ in range(4):
        step = solve_linear(estimate.transform_points(m), n, normal_equations)
        estimate = step.compose(estimate)
    assert estimate.distance_to(truth) < 1e-6 and abs(estimate.yaw - truth.yaw) < 1e-6
    assert solve_linear(m[:1], n[:1]) is None  # one pair cannot fix three unknowns


def test_consensus_drops_an_outlier_that_association_let_through() -> None:
    model = np.array([[5.0, 2.5], [-5.0, 2.5], [-5.0, -2.5], [5.0, -2.5], [1.0, 0.0]])
    truth = Pose2D(0.1, 0.05, 0.03)
    measured = truth.inverse().transform_points(model)
    measured[4] += (0.6, -0.4)  # a box corner where a model corner is expected
    rows, cols = associate(measured, model, gate_m=1.0)
    assert len(rows) == 5  # the gate alone keeps it
    keep = consensus(measured[rows], model[cols], tol_m=0.15)
    assert sorted(rows[keep]) == [0, 1, 2, 3]
    fixed = solve_rigid(measured[rows[keep]], model[cols[keep]])
    assert fixed.distance_to(truth) < 1e-9
    biased = solve_rigid(measured[rows], model[cols])
    assert biased.distance_to(truth) > 0.05


def test_the_symmetric_room_is_reported_as_ambiguous() -> None:
    truth = Pose2D(1.5, 0.8, 0.5)
    loc = Localiser(ROOM, PRESETS["robust"], np.random.default_rng(0), initial=None)
    est = loc.step(room_scan(truth))
    assert est.ambiguous and len(est.alternatives) == 1
    candidates = [est.pose, *est.alternatives]
    errors = [p.distance_to(truth) + abs(wrap_angle(p.yaw - truth.yaw)) for p in candidates]
    assert min(errors) < 0.03
    twin = est.alternatives[0]
    assert twin.distance_to(Pose2D(-est.pose.x, -est.pose.y)) < 1e-6  # half a turn about the centre


def test_a_prior_picks_the_consistent_hypothesis() -> None:
    truth = Pose2D(1.5, 0.8, 0.5)
    loc = Localiser(ROOM, PRESETS["robust"], np.random.default_rng(0),
                    initial=Pose2D(1.8, 0.5, 0.3))
    for _ in range(3):
        est = loc.step(room_scan(truth))
    assert not est.ambiguous and est.valid
    assert est.pose.distance_to(truth) < 0.02 and abs(wrap_angle(est.pose.yaw - truth.yaw)) < 0.01


def test_same_seed_same_localise_trial() -> None:
    spec = TrialSpec(world="box1", seed=11, preset="robust", duration_s=4.0,
                     task="localise-moving")
    a, b = run_trial(spec), run_trial(spec)
    assert json.dumps(deterministic_part(a), sort_keys=True) == \
        json.dumps(deterministic_part(b), sort_keys=True)
    assert "timing" in a and "timing" not in deterministic_part(a)
    assert a["estimates"] == 40 and a["converged_pos_err_m"]["mean"] < 0.02


@pytest.mark.integration
def test_live_localiser_tracks_the_robot_and_drops_garbage(services) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ("--connect", endpoint, "--world", "box1", "--seed", "2")
    services("router", "--listen", endpoint)
    services("sim", *common, "--speed", "1", "--start=-2,0.5,0.3")
    services("lidar", *common)
    localiser = services("localiser", *common, "--initial=-2.3,0.8,0.1")
    truth: dict[float, dict] = {}
    estimates: list[dict] = []
    lock = threading.Lock()

    def on_sample(sample) -> None:
        data = msgpack.unpackb(sample.payload.to_bytes())
        with lock:
            if str(sample.key_expr).endswith("sim/pose"):
                truth[data["t"]] = data
            else:
                estimates.append(data)

    with zenoh.open(client_config(endpoint)) as session:
        subs = [session.declare_subscriber("robot/r0/sim/pose", on_sample),
                session.declare_subscriber("robot/r0/localiser/pose", on_sample)]
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and len(estimates) < 20:
            time.sleep(0.1)
        for payload in (b"\x00garbage", msgpack.packb({"n": 1})):
            session.put("robot/r0/lidar/scan", payload)
            session.put("robot/r0/odom", payload)
            time.sleep(0.3)
        time.sleep(1.0)
        for sub in subs:
            sub.undeclare()
    with lock:
        scored = [(e, truth[e["t"]]) for e in estimates if e["t"] in truth]
    assert len(scored) >= 15
    for est, pose in scored[5:]:
        assert math.hypot(est["x"] - pose["x"], est["y"] - pose["y"]) < 0.05
        assert est["valid"] == 1
    assert localiser.alive()
    localiser.terminate()
    # latest-only inboxes: garbage replaced by a newer message before the loop looks at it
    # is never decoded, so only an upper bound is exact
    counted = re.search(r"messages in \((\d+) malformed", localiser.output())
    assert counted and 1 <= int(counted.group(1)) <= 4, localiser.output()
    assert "Traceback" not in localiser.output()


finite = st.floats(-3.0, 3.0, allow_nan=False)


@given(x=finite, y=finite, yaw=st.floats(-3.1, 3.1), ox=finite, oy=finite,
       oyaw=st.floats(-3.1, 3.1))
def test_a_localiser_that_joins_late_carries_its_start_by_all_the_odometry(
        x, y, yaw, ox, oy, oyaw) -> None:
    """The initial pose is where odometry began: the first odometry heard, however late,
    moves the estimate by all of it (a live localiser may start after the robot moved)."""
    start, odom = Pose2D(x, y, yaw), Pose2D(ox, oy, oyaw)
    loc = Localiser(load_world("box1").rooms, PRESETS["robust"], np.random.default_rng(0),
                    start)
    loc.predict(odom)
    expected = start.compose(odom)
    assert loc.pose.x == pytest.approx(expected.x, abs=1e-9)
    assert loc.pose.y == pytest.approx(expected.y, abs=1e-9)
    assert wrap_angle(loc.pose.yaw - expected.yaw) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("wrong_by", [Pose2D(0.0, 0.0, math.pi / 2), Pose2D(1.5, -1.0, 2.5)])
def test_a_lost_robust_localiser_finds_itself_again_from_the_scan(wrong_by) -> None:
    """An estimate that no scan can confirm (here 90 degrees or metres off) is searched
    for again over the whole map after ``recover_after`` invalid scans."""
    truth = Pose2D(1.5, 0.8, 0.5)
    loc = Localiser(ROOM, PRESETS["robust"], np.random.default_rng(0),
                    initial=truth.compose(wrong_by))
    first = loc.step(room_scan(truth))
    assert not first.valid
    for k in range(PRESETS["robust"].recover_after):
        est = loc.step(room_scan(truth, seed=k + 1))
    assert est.valid and loc.recoveries == 1
    twin = Pose2D(-truth.x, -truth.y, wrap_angle(truth.yaw + math.pi))  # the room's symmetry
    assert est.ambiguous
    assert min(est.pose.distance_to(p) + abs(wrap_angle(est.pose.yaw - p.yaw))
               for p in (truth, twin)) < 0.03
    steady = loc.step(room_scan(truth, seed=99))
    assert steady.valid and loc.recoveries == 1  # found: tracking again, no more searching


def test_the_faithful_preset_never_searches_again() -> None:
    truth = Pose2D(1.5, 0.8, 0.5)
    loc = Localiser(ROOM, PRESETS["seed"], np.random.default_rng(0),
                    initial=truth.compose(Pose2D(0.0, 0.0, math.pi / 2)))
    for k in range(10):
        loc.step(room_scan(truth, seed=k))
    assert loc.recoveries == 0


@pytest.mark.integration
@pytest.mark.parametrize("world", ["box1", "box2"])
def test_a_live_localiser_started_while_the_robot_spins_tracks_it(services, world) -> None:
    """The spinning preset, and the localiser started 3 s late: it still tracks (its start
    stands at the odometry origin, and a lost estimate is searched for again)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    common = ("--connect", endpoint, "--world", world, "--seed", "1")
    services("router", "--listen", endpoint)
    services("sim", *common, "--speed", "1")
    services("lidar", *common)
    services("controller", *common, "--behaviour", "sweep", "--preset", "paper")
    truth: dict[float, dict] = {}
    estimates: list[dict] = []
    lock = threading.Lock()

    def on_sample(sample) -> None:
        data = msgpack.unpackb(sample.payload.to_bytes())
        with lock:
            (truth.__setitem__(data["t"], data) if str(sample.key_expr).endswith("sim/pose")
             else estimates.append(data))

    with zenoh.open(client_config(endpoint)) as session:
        subs = [session.declare_subscriber("robot/r0/sim/pose", on_sample),
                session.declare_subscriber("robot/r0/localiser/pose", on_sample)]
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not any(abs(p["wz"]) > 1.0
                                                      for p in list(truth.values())):
            time.sleep(0.1)
        time.sleep(3.0)  # spinning for a while before the localiser starts
        services("localiser", *common, "--initial=start")
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline and len(estimates) < 60:
            time.sleep(0.1)
        for sub in subs:
            sub.undeclare()
    with lock:
        scored = [(e, truth[e["t"]]) for e in estimates if e["t"] in truth]
    assert len(scored) >= 50, (len(scored), len(estimates))
    last = scored[-20:]  # the last 2 s
    errors = [math.hypot(e["x"] - p["x"], e["y"] - p["y"]) for e, p in last]
    assert max(errors) < 0.05, errors
    assert all(e["valid"] == 1 for e, _ in last)
