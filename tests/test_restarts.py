"""A simulator restart or an impossible pose never corrupts a result: it invalidates it."""

from __future__ import annotations

import dataclasses
import itertools
import math
import subprocess
import sys
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.coverage.evaluator import CoverageConfig, CoverageEvaluator
from services.coverage.task import CoverageTrial
from shared import keys
from shared import messages as m
from shared.geometry import Pose2D
from shared.roles.evaluator import EvaluatorNode
from shared.roles.node import LEAP_S, RunWatch
from shared.world_loader import load_world
from tests.conftest import ROOT, live_results

BOX1 = load_world("box1")


NUMBER = itertools.count()  # as a bus numbers each key's messages: in the order made


def pose(t: float, x: float, y: float = 0.0, run: str = "a") -> m.Pose:
    return m.Pose(t=t, x=x, y=y, yaw=0.0, vx=0.0, vy=0.0, wz=0.0, run=run, seq=next(NUMBER))


def drive(ev: CoverageEvaluator, path: list[tuple[float, float, float]]) -> None:
    for t, x, y in path:
        ev.update(t, Pose2D(x, y, 0.0))


def test_a_teleport_is_neither_swept_nor_distance_and_invalidates_the_trial() -> None:
    start = Pose2D(-4.0, -1.5, 0.0)
    leg1 = [(0.1 * k, -4.0 + 0.05 * k, -1.5) for k in range(21)]        # 1 m at 0.5 m/s
    leg2 = [(2.1 + 0.1 * k, 3.0 + 0.05 * k, 1.5) for k in range(21)]   # after a 6.7 m jump
    jumped = CoverageEvaluator(BOX1, start, CoverageConfig(duration_s=60))
    drive(jumped, leg1 + leg2)
    apart = CoverageEvaluator(BOX1, start, CoverageConfig(duration_s=60))
    drive(apart, leg1)
    apart.update(2.1, Pose2D(3.0, 1.5, 0.0), continuous=False)
    drive(apart, leg2[1:])
    result = jumped.result()
    assert result["valid"] is False
    assert "jumped 6.71 m in 0.10 s at t=2.10 s" in result["invalid_reason"]
    assert result["distance_m"] == pytest.approx(2.0, abs=1e-6)  # the two legs only
    assert result["swept_pct"] == apart.result()["swept_pct"]    # no stripe across the room
    normal = CoverageEvaluator(BOX1, start, CoverageConfig(duration_s=60))
    drive(normal, leg1)
    assert "valid" not in normal.result()  # a fast but possible motion is fine


def admitted_ts(watch: RunWatch, msgs) -> list[float]:
    """The times of what the watch hands on, for these messages in turn."""
    return [m2.t for msg in msgs for _, m2 in watch.check(keys.POSE, msg)]


def test_the_run_watch_takes_a_new_run_only_once_it_alone_spoke_for_a_second() -> None:
    watch = RunWatch()
    old = [pose(0.1 * k, 0, run="a") for k in range(20)]
    assert admitted_ts(watch, old) == [msg.t for msg in old]
    new = [pose(0.01 * k, 0, run="b") for k in range(101)]  # t = 0 .. 1.00 s
    assert admitted_ts(watch, new[:100]) == [] and not watch.restarted
    assert [msg.t for _, msg in watch.check(keys.POSE, new[100])] == [msg.t for msg in new]
    assert watch.restarted and "restarted (run a -> b) after t=1.90 s" in watch.reason
    assert admitted_ts(watch, [pose(1.01, 0, run="b")]) == [1.01]
    assert watch.foreign == 0 and watch.clashes == 0


def test_two_runs_at_once_are_a_clash_and_the_first_stays_followed() -> None:
    watch = RunWatch()
    got = []
    for k in range(300):  # a second simulator (or a replay) at the same rate, 3 s long
        got += admitted_ts(watch, [pose(30 + 0.01 * k, 0, run="live"),
                                   pose(0.01 * k, 5, run="replay")])
    assert got == [30 + 0.01 * k for k in range(300)] and not watch.restarted
    assert watch.clashes == 299 and watch.foreign == 299 and watch.run == "live"


def test_stale_and_stray_messages_of_the_followed_run_are_dropped() -> None:
    watch = RunWatch()
    assert admitted_ts(watch, [pose(1.0, 0), pose(1.1, 0), pose(0.5, 0)]) == [1.0, 1.1]
    assert watch.stale == 1
    assert admitted_ts(watch, [pose(9e8, 0), pose(1.2, 0)]) == [1.2]  # a leap, then not
    assert watch.foreign == 1
    assert admitted_ts(watch, [pose(5.0, 0), pose(5.1, 0)]) == [5.0, 5.1]  # a real leap
    assert admitted_ts(watch, [pose(7e8, 0), pose(8e8, 0), pose(5.2, 0)]) == [5.2]  # two lies
    assert not watch.restarted


def test_messages_without_a_run_are_judged_by_time() -> None:
    watch = RunWatch()
    cmd = lambda t: m.VelocityCommand(t=t, vx=0.0, vy=0.0, wz=0.0)  # noqa: E731
    live = [watch.check(keys.CMD_AUTO, cmd(20 + 0.1 * k)) for k in range(5)]
    assert all(len(a) == 1 for a in live)
    assert watch.check(keys.CMD_AUTO, cmd(3.0)) == []  # one old message: set aside
    assert len(watch.check(keys.CMD_AUTO, cmd(20.5))) == 1 and watch.foreign == 1
    for k in range(10):
        assert watch.check(keys.CMD_AUTO, cmd(0.1 * k)) == []
    assert len(watch.check(keys.CMD_AUTO, cmd(1.0))) == 11 and watch.restarted
    assert "sim time went back from 20.50 s to 0.00 s" in watch.reason


def test_scans_carry_the_run_of_the_pose_they_were_sensed_from() -> None:
    from services.core.registry import SENSORS
    from shared.roles.sensor import SensorNode
    node = SensorNode(SENSORS.get("lidar").make(BOX1, 0), live=True)
    try:
        scans = [out for k in range(3) for _, out in node.receive(
            keys.POSE, pose(0.1 * k, -4.0, -1.5, run="live"))]
        assert [s.run for s in scans] == ["live"] * 3
        assert node.receive(keys.POSE, pose(0.35, 2.0, 1.0, run="forged")) == []  # foreign
        assert node.foreign == 1
    finally:
        node.close()


STREAM = [pose(0.008 * k, 0.01 * k, run="live") for k in range(400)]


@given(at=st.integers(1, len(STREAM)), t=st.floats(0.0, 1e9),
       run=st.sampled_from(["live", "other", ""]))
def test_no_single_message_anywhere_changes_what_the_node_is_handed(at, t, run) -> None:
    """Once the watch follows a run (its first message), one stray message at any time costs
    nothing if it is of another run, and if it is of the followed run at most the live
    messages stamped within LEAP_S before it; the rest go on, once and in order."""
    watch = RunWatch()
    stray = pose(t, -7.0, run=run)
    got = []
    for k, msg in enumerate(STREAM):
        if k == at:
            got += [m2 for _, m2 in watch.check(keys.POSE, stray)]
        got += [m2 for _, m2 in watch.check(keys.POSE, msg)]
    assert not watch.restarted
    real = [msg for msg in got if msg.x != -7.0]
    lost = [msg for msg in STREAM if msg not in real]
    assert real == [msg for msg in STREAM if msg not in lost]  # in order, once
    if run != "live":
        assert not lost and len(got) == len(real)
    else:
        assert all(STREAM[at - 1].t < msg.t <= t for msg in lost)
        assert t - STREAM[at - 1].t <= LEAP_S or not lost


def test_the_live_evaluator_closes_a_cut_trial_as_invalid_and_starts_again() -> None:
    closed: list[tuple[dict, str]] = []
    make = lambda: CoverageTrial(BOX1, CoverageConfig(duration_s=30))  # noqa: E731
    node = EvaluatorNode(make(), "coverage", restart=make,
                         on_closed=lambda cut, why: closed.append((cut.result(), why)))
    for k in range(30):
        node.receive(keys.POSE, pose(0.1 * k, -4.0 + 0.04 * k, run="first"))
    for k in range(30):  # the sim restarted: back at the start, at t = 0
        node.receive(keys.POSE, pose(0.1 * k, -4.0 + 0.04 * k, run="second"))
    assert len(closed) == 1 and "restarted (run first -> second)" in closed[0][1]
    assert node.foreign == 0
    assert closed[0][0]["distance_m"] == pytest.approx(1.16, abs=1e-6)
    result = node.evaluator.result()
    assert result["distance_m"] == pytest.approx(1.16, abs=1e-6) and "valid" not in result
    assert node.first_pose.run == "second" and node.restarts == 1


@pytest.mark.integration
def test_killing_the_live_sim_gives_an_invalid_trial_and_a_new_one_marked_why(services, router,
                                                                         tmp_path) -> None:
    common = ("--connect", router, "--world", "box1")
    sim = services("sim", *common)
    services("lidar", *common)
    services("controller", *common, "--behaviour", "sweep", "--preset", "final")
    coverage = services("evaluator", "--task", "coverage", *common,
             "--duration", "600", "--out", str(tmp_path))
    time.sleep(8.0)  # the robot is sweeping
    sim.proc.kill()
    sim.proc.wait()
    services("sim", *common)  # as compose's restart policy would
    deadline = time.monotonic() + 30
    while not live_results(tmp_path) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(3.0)  # the new trial runs
    coverage.terminate()
    (cut_folder, invalid), (fresh_folder, fresh) = live_results(tmp_path)  # two, in order
    assert invalid["valid"] is False and "the simulator restarted" in invalid["invalid_reason"]
    assert invalid["distance_m"] > 0.5
    # the new trial is whole, but its base stood while the controller took up the new run
    assert fresh["invalid_before"] == 1 and fresh["undriven"]["total_s"] > 0.5, fresh
    assert fresh["valid"] is False and "no fresh command" in fresh["invalid_reason"]
    start = BOX1.start.pose
    assert math.dist(fresh["start"][:2], (start.x, start.y)) < 0.05  # back at the start
    assert fresh["distance_m"] < invalid["distance_m"] + 5.0  # no jump counted
    assert (cut_folder / "coverage.png").exists() and (fresh_folder / "coverage.png").exists()
    assert (tmp_path / "latest").resolve() == fresh_folder.resolve()


@pytest.mark.integration
def test_a_recording_replayed_onto_a_live_stack_leaves_its_trial_valid(zencomp_up,
                                                                       tmp_path) -> None:
    recording = tmp_path / "other.mcap"
    subprocess.run([sys.executable, "-m", "services", "trial", "--task", "coverage", "--world",
                    "simple", "--seed", "5", "--duration", "12", "--record", str(recording),
                    "--out", str(tmp_path / "trial")], cwd=ROOT, check=True, capture_output=True,
                   timeout=120)
    results = tmp_path / "live"
    up = zencomp_up("--world", "simple", "--no-viewer", "--duration", "17", "--results",
                    str(results), "--open")  # a replay puts every key: an open bus's risk
    deadline = time.monotonic() + 30
    while "started coverage" not in up.output():
        assert time.monotonic() < deadline, up.output()
        time.sleep(0.1)
    time.sleep(3.0)
    replay = subprocess.run([sys.executable, "-m", "services", "replay", str(recording),
                             "--connect", up.endpoint], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)  # every key, at the recorded pace
    assert replay.returncode == 0, replay.stderr
    assert up.wait(60) == 0, up.output()
    (folder, result), = live_results(results)  # one trial, not cut
    assert result["complete"] is True and "valid" not in result, result.get("invalid_reason")
    assert result["invalid_before"] == 0
    assert result["foreign_poses"] >= 600 and result["run_clashes"] >= 60, result
    assert "two simulator runs publish at once" in up.output()


def test_a_second_stream_of_the_followed_run_is_found_and_marks_the_trial() -> None:
    """A client copying the run's identity numbers its own messages: interleaved with the
    simulator's, one of the two goes back in seq, and the trial says so."""
    make = lambda: CoverageTrial(BOX1, CoverageConfig(duration_s=60))  # noqa: E731
    node = EvaluatorNode(make(), "coverage", restart=make)
    for k in range(30):  # the simulator alone: numbered 0, 1, 2, ...
        node.receive(keys.POSE, dataclasses.replace(pose(0.1 * k, -4.0 + 0.01 * k), seq=k))
    assert node.watch.doubled == 0 and "valid" not in node.result()
    for k in range(30, 60):  # a forger at 10x the rate, numbering from 1000
        node.receive(keys.POSE, dataclasses.replace(pose(0.1 * k, -4.0 + 0.01 * k), seq=k))
        for j in range(10):
            node.receive(keys.POSE, dataclasses.replace(
                pose(0.1 * k + 0.01 * j, -3.0 + 0.01 * j), seq=1000 + 10 * k + j))
    result = node.result()
    assert result["valid"] is False and "two publishers of sim/pose" in result["invalid_reason"]
    assert result["second_stream"] >= 29  # every simulator pose after the forger's first
    # a new run of the simulator is a fresh start: its own numbering, no mark carried over
    watch = RunWatch()
    admitted_ts(watch, [dataclasses.replace(pose(10 + 0.1 * k, 0), seq=k % 10)
                        for k in range(20)])  # numbered 0..9 twice: two streams
    assert watch.doubled == 10 and watch.doubled_reason is not None
    admitted_ts(watch, [dataclasses.replace(pose(0.1 * k, 0, run="b"), seq=k)
                        for k in range(20)])
    assert watch.run == "b" and watch.doubled_reason is None and watch.doubled == 10


@pytest.mark.integration
@pytest.mark.parametrize("bus", ["open", "secured"])
def test_a_client_speaking_as_the_simulator_is_refused_or_marks_the_live_trial(
        zencomp_up, tmp_path, bus) -> None:
    """A client copies the run and puts poses along a lawnmower path at ten times the sim's
    rate, numbered its own way, and holds the tokens of a camera that does not run and of
    a given-up sim. On the open bus (--open) the trial is written, marked invalid; on the
    default, secured stack none of it reaches the stack: the trial is valid, and doctor
    sees neither token."""
    import msgpack
    import zenoh

    from tests.conftest import client_config
    results = tmp_path / "live"
    up = zencomp_up("--no-viewer", "--duration", "8", "--results", str(results),
                    *(["--open"] if bus == "open" else []))
    latest: list[dict] = []
    with zenoh.open(client_config(up.endpoint)) as session:
        fakes = [session.liveliness().declare_token(k) for k in (
            "zencomp/alive/r0/camera", "zencomp/given-up/r0/sim")]
        sub = session.declare_subscriber("robot/r0/sim/pose", lambda s: latest.append(
            msgpack.unpackb(s.payload.to_bytes())) if not latest or msgpack.unpackb(
                s.payload.to_bytes())["run"] == latest[0]["run"] else None)
        deadline = time.monotonic() + 60
        while len(latest) < 30:
            assert time.monotonic() < deadline, up.output()
            time.sleep(0.05)
        for k in itertools.count():  # about 600 a second, each just ahead of the sim's newest
            if up.proc.poll() is not None or k > 20000:
                break
            real = latest[-1]
            lane = (k // 100) % 8
            session.put("robot/r0/sim/pose", m.Pose(
                t=real["t"] + 0.001, x=-3.5 + 0.07 * (k % 100), y=-3.5 + lane, yaw=0.0, vx=0.3,
                vy=0.0, wz=0.0, run=real["run"]).to_bytes(seq=k))
            time.sleep(1 / 600)
            if k == 2000:  # while it forges: what does doctor, on the same endpoint, see?
                doctor = subprocess.run(
                    [sys.executable, "-m", "services", "doctor", "--connect", up.endpoint,
                     "--listen-s", "1", "--require", "sim,camera"], cwd=ROOT,
                    capture_output=True, text=True, timeout=60)
        sub.undeclare()
        for fake in fakes:
            fake.undeclare()
    assert up.wait(60) == 0, up.output()
    (_, result), = live_results(results)
    if bus == "open":
        assert result["valid"] is False, result
        assert "two publishers of sim/pose" in result["invalid_reason"], result
        assert result["second_stream"] > 100
        assert "another client speaks as the simulator" in up.output()
    else:
        assert result.get("valid", True) and "second_stream" not in result, result
        assert result["complete"] is True and result["foreign_poses"] == 0, result
        assert "required service 'camera' is not on the bus" in doctor.stdout, doctor.stdout
        assert "gave up on 'sim'" not in doctor.stdout


def test_a_would_be_restart_must_look_like_a_simulator_starting_again() -> None:
    watch = RunWatch()
    assert admitted_ts(watch, [pose(10 + 0.01 * k, 0, run="live") for k in range(50)])
    # two messages a second apart, a future run, a chain with holes: none takes over
    assert admitted_ts(watch, [pose(0.0, 0, run="x"), pose(5.0, 0, run="x")]) == []
    assert admitted_ts(watch, [pose(11.0 + 0.1 * k, 0, run="y") for k in range(30)]) == []
    assert admitted_ts(watch, [pose(0.6 * k, 0, run="z") for k in range(10)]) == []
    assert not watch.restarted and watch.run == "live"
    assert admitted_ts(watch, [pose(10.5, 0, run="live")]) == [10.5]


def test_a_first_pose_no_robot_can_be_at_does_not_start_the_trial() -> None:
    trial = CoverageTrial(BOX1, CoverageConfig(duration_s=30))
    node = EvaluatorNode(trial, "coverage")
    for x in (-400.0, 9.0):  # off the floor; beyond the room's walls
        assert node.receive(keys.POSE, pose(1.0, x)) == [] and node.first_pose is None
    assert trial.refused_starts == 2 and not trial.started
    node.receive(keys.POSE, pose(1.1, -4.0, -1.5))
    assert trial.started and node.first_pose.t == 1.1


def test_a_contact_of_another_run_is_not_the_trials() -> None:
    trial = CoverageTrial(BOX1, CoverageConfig(duration_s=30))
    node = EvaluatorNode(trial, "coverage", restart=lambda: trial)
    node.receive(keys.POSE, pose(1.0, -4.0, -1.5, run="live"))
    for run in ("", "other"):  # a forged or replayed contact
        node.receive(keys.CONTACT, m.Contact(t=1.05, x=0.0, y=0.0, count=1, run=run))
    assert trial.ev.contacts == 0 and node.foreign == 2
    node.receive(keys.CONTACT, m.Contact(t=1.06, x=-4.2, y=-1.5, count=1, run="live"))
    assert trial.ev.contacts == 1
