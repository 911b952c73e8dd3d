"""An evaluator owns its trial: holes in what it saw are counted, and a restart resumes
the trial from its checkpoint or marks it; it never starts a fresh one from mid-run."""

from __future__ import annotations

import dataclasses
import math
import signal
import time

import pytest

from services.coverage.evaluator import CoverageConfig
from services.coverage.task import CoverageTrial
from services.doors.task import DoorTrial
from services.evaluator.journal import TrialJournal, read_checkpoint
from services.localiser.task import LocaliseTrial
from shared import keys
from shared import messages as m
from shared.roles.evaluator import EvaluatorNode
from shared.roles.gaps import GapWatch
from shared.world_loader import load_world
from tests.conftest import live_results

SIMPLE, TWO_ROOMS = load_world("simple"), load_world("two_rooms")
PERIOD_S = 1 / 60  # the sim's pose period


def pose(k: int, run: str = "a", x0: float = -4.0) -> m.Pose:
    """The k-th pose of a robot driving +x at 0.5 m/s, numbered as the bus numbers it."""
    t = k * PERIOD_S
    return m.Pose(t=t, seq=k, x=x0 + 0.5 * t, y=0.0, yaw=0.0, vx=0.5, vy=0.0, wz=0.0, run=run)


def coverage(duration_s: float = 20.0) -> CoverageTrial:
    return CoverageTrial(SIMPLE, CoverageConfig(duration_s=duration_s, headings=8))


def test_the_gap_watch_counts_holes_in_sim_time_and_missing_numbers() -> None:
    watch = GapWatch()
    assert all(watch.see(k * PERIOD_S, k) for k in range(60))
    assert watch.see(1.6, 96) is False  # 0.62 s without a pose, 36 numbers missing
    assert watch.result() == {"count": 1, "total_s": pytest.approx(0.6167, abs=1e-3),
                              "lost": 36}
    assert watch.reason is None  # under the 1 s that makes a trial invalid
    assert watch.see(4.5, 270) is False and watch.reason is not None  # 3.5 s in all
    assert "2 gap(s)" in watch.reason and watch.see(4.5 + PERIOD_S, 271)


@pytest.mark.parametrize("make", [
    lambda: coverage(),
    lambda: DoorTrial(TWO_ROOMS, 20.0),
    lambda: LocaliseTrial(SIMPLE, 20.0),
], ids=["coverage", "doors", "localise"])
def test_every_evaluator_marks_a_stream_with_long_holes_invalid(make) -> None:
    """A recorded stream with holes (a paused evaluator, a restarted router): each
    task's result says how much it never saw, and 3 s of holes make it invalid."""
    whole, holed = (EvaluatorNode(make(), "x", restart=make) for _ in range(2))  # live
    for k in range(600):  # 10 s
        msg = pose(k)
        whole.receive(keys.POSE, msg)
        if not (120 <= k < 180 or 300 <= k < 450):  # 1 s and 2.5 s missing
            holed.receive(keys.POSE, msg)
    assert whole.result()["gaps"] == {"count": 0, "total_s": 0.0, "lost": 0}
    assert whole.result().get("valid") is not False
    result = holed.result()
    assert result["gaps"]["count"] == 2 and result["gaps"]["lost"] == 60 + 150
    assert result["gaps"]["total_s"] == pytest.approx((61 + 151) * PERIOD_S, abs=1e-6)
    assert result["valid"] is False and "no pose for 3.53 s" in result["invalid_reason"]


def driven(k: int, by: str) -> m.Pose:
    return dataclasses.replace(pose(k), driven_by=by)


def test_an_autonomous_base_left_without_commands_marks_the_trial() -> None:
    """The sim says on each pose what drives the base; a controller that stalls (or the
    LiDAR it waits for, or the bus) leaves it braking: 1 s of that in all is too much."""
    node = EvaluatorNode(coverage(), "coverage", restart=coverage)
    for k in range(600):  # auto, then 1.5 s with no fresh command at t=4, then auto again
        node.receive(keys.POSE, driven(k, "" if k < 30 or 240 <= k < 330 else "auto"))
    result = node.result()  # the start, before the controller's first command, is not held
    assert result["undriven"] == {"count": 1, "total_s": pytest.approx(1.5, abs=1e-6)}
    assert result["valid"] is False and "no fresh command for 1.50 s" in result["invalid_reason"]
    person = EvaluatorNode(coverage(), "coverage", restart=coverage)
    for k in range(600):  # a person on the joystick who pauses: that is how it was driven
        person.receive(keys.POSE, driven(k, "teleop" if k % 200 < 100 else ""))
    assert person.result()["undriven"]["total_s"] == 0 and "valid" not in person.result()


def live_node(journal: TrialJournal | None = None, duration_s: float = 20.0,
              closed: list | None = None) -> EvaluatorNode:
    closed = [] if closed is None else closed
    return EvaluatorNode(coverage(duration_s), "coverage", restart=lambda: coverage(duration_s),
                         on_closed=lambda cut, why: closed.append((cut.result(), why)),
                         on_fed=journal.append if journal else None,
                         on_decided=journal.restart_with if journal else None)


def test_a_killed_evaluator_resumes_its_trial_from_the_checkpoint(tmp_path) -> None:
    path = tmp_path / ".inflight" / "coverage-r0.journal"
    unharmed = live_node()
    for k in range(1210):  # 20 s: the whole trial
        unharmed.receive(keys.POSE, pose(k))
    journal = TrialJournal(path)
    first = live_node(journal)
    for k in range(720):  # 12 s, then SIGKILL: the journal is all that is left
        first.receive(keys.POSE, pose(k))
    journal.close()  # as if the kill came right after a periodic flush
    checkpoint = read_checkpoint(path, CoverageTrial.inputs)
    assert 700 <= len(checkpoint.fed) <= 720 and checkpoint.run == "a"
    closed: list = []
    second = live_node(TrialJournal(path), closed=closed)
    second.take_up(checkpoint)
    for k in range(765, 1210):  # back 0.75 s later, on the same sim run
        second.receive(keys.POSE, pose(k))
    assert closed == [] and second.done
    result, whole = second.result(), unharmed.result()
    assert result["resumed"]["count"] == 1
    assert result["resumed"]["unevaluated_s"] == pytest.approx(0.75, abs=0.02)
    assert second.first_pose.t == 0.0  # the trial that began at the start, not at 13 s
    assert result["sim_duration_s"] == pytest.approx(whole["sim_duration_s"], abs=0.1)
    # from the last sample before the kill (11.9 s) to the first after (12.75 s): 0.85 s
    # at 0.5 m/s not driven
    assert result["distance_m"] == pytest.approx(whole["distance_m"] - 0.425, abs=0.03)
    assert result["gaps"]["count"] == 1 and "valid" not in result  # 0.77 s: under 1 s


def journalled(path) -> TrialJournal:
    """A journal of the first 5 s of a trial on sim run ``a``, still open."""
    journal = TrialJournal(path)
    first = live_node(journal)
    for k in range(300):
        first.receive(keys.POSE, pose(k))
    return journal


def test_a_checkpoint_whose_run_is_gone_is_written_invalid_and_a_new_trial_begins(
        tmp_path) -> None:
    path = tmp_path / "j"
    journalled(path).close()
    with path.open("ab") as fh:
        fh.write(b"\x08sim/pose\x00\x00\x00\x04junk")  # a garbled record, skipped
        fh.write(b"\x08sim/pose\x00\x00\x00\x40torn")  # killed in the middle of one
    closed: list = []
    second = live_node(TrialJournal(path), closed=closed)
    second.take_up(read_checkpoint(path, CoverageTrial.inputs))
    for k in range(60):  # the sim restarted meanwhile: another run, from its start
        second.receive(keys.POSE, pose(k, run="b"))
    (cut, why), = closed  # sampled every 0.1 s up to t=4.9 s, at 0.5 m/s
    assert "sim run a was gone" in why and cut["distance_m"] == pytest.approx(2.45, abs=1e-6)
    assert second.first_pose.run == "b" and "resumed" not in second.result()
    assert read_checkpoint(path, CoverageTrial.inputs).run == "b"  # the journal is the new one


def test_a_trial_stopped_and_written_is_not_written_again_when_its_run_is_gone(
        tmp_path) -> None:
    path = tmp_path / "j"
    journal = journalled(path)
    journal.mark_written()
    journal.close()
    closed: list = []
    second = live_node(TrialJournal(path), closed=closed)
    checkpoint = read_checkpoint(path, CoverageTrial.inputs)
    assert checkpoint.written
    second.take_up(checkpoint)
    second.receive(keys.POSE, pose(0, run="b"))
    assert closed == []


@pytest.mark.integration
def test_a_live_evaluator_killed_mid_trial_resumes_the_same_trial(services, router,
                                                                 tmp_path) -> None:
    common = ("--connect", router, "--world", "box1")
    services("sim", *common)
    services("lidar", *common)
    services("controller", *common, "--behaviour", "sweep", "--preset", "final")
    evaluator = ("evaluator", "--task", "coverage", *common, "--duration", "16",
                 "--out", str(tmp_path))
    first = services(*evaluator)
    deadline = time.monotonic() + 60
    while not list(tmp_path.glob(".inflight/*.journal")) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(4.0)  # some seconds of the trial are checkpointed
    first.proc.send_signal(signal.SIGKILL)
    first.proc.wait()
    second = services(*evaluator)  # as the supervisor or compose would restart it
    deadline = time.monotonic() + 90
    while second.proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    (_, result), = live_results(tmp_path)  # one trial, written once
    assert result["complete"] is True and result["resumed"]["count"] == 1, result
    assert result["resumed"]["unevaluated_s"] > 0.1
    box1 = load_world("box1").start.pose
    assert math.dist(result["start"][:2], (box1.x, box1.y)) < 0.3  # the trial's own start
    assert result["sim_duration_s"] == pytest.approx(16.0, abs=0.1)
    away_s = result["resumed"]["unevaluated_s"]  # a hole too, once longer than a gap
    assert result["gaps"]["count"] == (1 if away_s > 0.5 else 0), result
    assert not list(tmp_path.glob(".inflight/*.journal"))  # over: no checkpoint left
