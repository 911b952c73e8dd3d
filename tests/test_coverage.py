"""Coverage evaluator: hand-counted tiles, monotone swept area, reachable floor."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.coverage.evaluator import CoverageConfig, CoverageEvaluator
from services.coverage.render import render_map
from services.coverage.task import CoverageTrial
from shared import keys
from shared import messages as m
from shared.geometry import Pose2D
from shared.results import write_png_atomic
from shared.roles.evaluator import EvaluatorNode
from shared.world_loader import load_world


def run_path(ev: CoverageEvaluator, xy: list[tuple[float, float]], yaw: float = 0.0,
             dt: float = 0.1) -> None:
    for k, (x, y) in enumerate(xy):
        ev.update(k * dt, Pose2D(x, y, yaw))


def line(x0: float, x1: float, y: float, step: float = 0.05) -> list[tuple[float, float]]:
    n = int(round(abs(x1 - x0) / step)) + 1
    return [(x0 + (x1 - x0) * i / (n - 1), y) for i in range(n)]


def test_tiles_of_a_scripted_path_match_a_hand_count() -> None:
    world = load_world("simple")
    # 200 tiles of 0.5 m; the path runs along y = 0.1 from x = -4.0 to x = 4.0
    ev = CoverageEvaluator(world, Pose2D(-4.0, 0.1, 0.0))
    run_path(ev, line(-4.0, 4.0, 0.1))
    # original alignment: tile k spans [-5.25 + 0.5 k, -4.75 + 0.5 k): k = 2 .. 18
    assert ev.total_tiles == 200
    assert ev.tiles_pct == pytest.approx(100 * 17 / 200)


def test_original_tile_alignment_is_shifted_half_a_tile() -> None:
    world = load_world("simple")
    path = line(-4.7, -4.3, 0.1)
    shifted = CoverageEvaluator(world, Pose2D(-4.7, 0.1, 0.0))
    run_path(shifted, path)
    aligned = CoverageEvaluator(world, Pose2D(-4.7, 0.1, 0.0),
                                CoverageConfig(tile_alignment="room"))
    run_path(aligned, path)
    # original keys rint((x + 5) / 0.5): x in [-4.75, -4.25) is key 1, x >= -4.25 key 2
    assert shifted.tiles_pct == pytest.approx(100 * 1 / 200)
    # room-aligned tiles: [-5, -4.5) and [-4.5, -4.0)
    assert aligned.tiles_pct == pytest.approx(100 * 2 / 200)


@given(st.lists(st.tuples(st.floats(-4.5, 4.5), st.floats(-2.0, 2.0), st.floats(-3, 3)),
                min_size=2, max_size=25))
def test_swept_and_tiles_never_decrease(poses) -> None:
    world = load_world("box2")
    ev = CoverageEvaluator(world, Pose2D(0.0, 0.0, 0.0), CoverageConfig(headings=8))
    swept, tiles = [], []
    for k, (x, y, yaw) in enumerate(poses):
        ev.update(0.1 * k, Pose2D(x, y, yaw))
        swept.append(ev.swept_pct)
        tiles.append(ev.tiles_pct)
    assert all(b >= a for a, b in zip(swept, swept[1:], strict=False))
    assert all(b >= a for a, b in zip(tiles, tiles[1:], strict=False))
    assert 0 < swept[-1] <= 100 and tiles[-1] <= ev.best_tiles_pct


def small_world(tmp_path: Path) -> Path:
    text = """
name = "small"
[[rooms]]
name = "r"
center = [0.0, 0.0]
size_m = [1.6, 1.2]
[start]
region_min = [-0.1, -0.1]
region_max = [0.1, 0.1]
pose = [0.0, 0.0, 0.0]
clearance_m = 0.35
"""
    for name, a, b in (("n", (-0.85, 0.65), (0.85, 0.65)), ("s", (-0.85, -0.65), (0.85, -0.65)),
                       ("e", (0.85, -0.6), (0.85, 0.6)), ("w", (-0.85, -0.6), (-0.85, 0.6))):
        text += (f'[[walls]]\nname = "{name}"\nfrom = [{a[0]}, {a[1]}]\nto = [{b[0]}, {b[1]}]\n'
                 "thickness_m = 0.1\nheight_m = 1.0\n")
    path = tmp_path / "small.toml"
    path.write_text(text)
    return path


def test_visiting_every_reachable_pose_sweeps_100_percent(tmp_path: Path) -> None:
    world = load_world(small_world(tmp_path))
    ev = CoverageEvaluator(world, world.start.pose, CoverageConfig(duration_s=1e6, headings=8))
    xs, ys = ev.grid.centres()
    centres = list(zip(xs[ev.reach.centres > 0], ys[ev.reach.centres > 0], strict=True))
    assert centres
    t = 0.0
    for yaw in [2 * math.pi * k / 8 for k in range(8)]:
        for x, y in centres:
            t += 0.1
            ev.update(t, Pose2D(float(x), float(y), yaw), continuous=False)
    assert ev.swept_pct == pytest.approx(100.0)
    # half the poses leave part of the floor unswept
    half = CoverageEvaluator(world, world.start.pose, CoverageConfig(headings=8))
    for k, (x, y) in enumerate(centres[: len(centres) // 3]):
        half.update(0.1 * (k + 1), Pose2D(float(x), float(y), 0.0), continuous=False)
    assert half.swept_pct < 90.0


def test_reachable_floor_excludes_obstacles() -> None:
    simple, box1, box2 = (CoverageEvaluator(load_world(n), Pose2D(0.0, 0.0, 0.0))
                          for n in ("simple", "box1", "box2"))
    assert simple.reach.floor_area_m2(simple.grid) == pytest.approx(50.0, abs=0.05)
    box_area = 0.6 * 0.6
    assert box1.reach.floor_area_m2(box1.grid) == pytest.approx(50.0 - box_area, abs=0.05)
    assert box2.reach.floor_area_m2(box2.grid) == pytest.approx(50.0 - 2 * box_area, abs=0.05)
    row, col = box1.grid.cell_of(3.95, 0.2)  # the box centre
    assert box1.reach.floor[row, col] == 0 and box1.reach.centres[row, col] == 0
    # every tile of the plain room can hold the robot centre; one under the box cannot
    assert simple.best_tiles_pct == 100.0
    assert box1.best_tiles_pct == pytest.approx(99.5)


def test_distance_timeline_and_trial_end() -> None:
    world = load_world("simple")
    ev = CoverageEvaluator(world, Pose2D(-4.0, 0.0, 0.0), CoverageConfig(duration_s=5.0))
    for k in range(100):  # 0.5 m/s for 10 s, poses at 60 Hz
        t = k / 10
        ev.update(t, Pose2D(-4.0 + 0.5 * t, 0.0, 0.0))
    assert ev.done and ev.elapsed_s == pytest.approx(5.0)
    assert ev.distance_m == pytest.approx(2.5, abs=1e-9)
    assert [row[0] for row in ev.timeline] == pytest.approx([0, 1, 2, 3, 4, 5])
    assert ev.result()["sim_duration_s"] == pytest.approx(5.0)


def test_map_png_is_written_whole(tmp_path: Path) -> None:
    world = load_world("box1")
    ev = CoverageEvaluator(world, Pose2D(0.0, 0.0, 0.0))
    run_path(ev, line(-3.0, 3.0, 0.0))
    path = tmp_path / "maps" / "m.png"
    write_png_atomic(path, render_map(ev, "test"))
    import cv2
    img = cv2.imread(str(path))
    assert img is not None and img.shape[0] > 100 and img.shape[1] > 200
    assert list(tmp_path.joinpath("maps").iterdir()) == [path]  # no temporary left behind
    assert np.any(np.all(img == (0, 140, 255), axis=2))  # visited tiles drawn


def test_a_60_hz_pose_stream_is_sampled_every_100_ms() -> None:
    world = load_world("box1")
    ev = CoverageEvaluator(world, Pose2D(-4.0, 0.0, 0.0), CoverageConfig(duration_s=10.0))
    for k in range(601):  # the sim's tick rate: t = 0, 1/60, ..., 10 s
        t = k / 60.0
        ev.update(t, Pose2D(-4.0 + 0.3 * t, 0.0, 0.0))
    times = [t for t, _, _ in ev.trajectory]
    assert len(times) == 101  # 0, 0.1, ..., 10.0 s
    assert all(abs(t - round(t, 1)) < 1 / 60 for t in times)
    assert ev.distance_m == pytest.approx(3.0, abs=1e-9)


@pytest.mark.integration
def test_a_live_trial_stopped_by_ctrl_c_is_written_as_incomplete(services, router,
                                                                 tmp_path) -> None:
    import json
    import signal
    import time
    common = ("--connect", router, "--world", "box1")
    services("sim", *common)
    coverage = services("evaluator", "--task", "coverage", *common,
             "--duration", "600", "--out", str(tmp_path))
    time.sleep(5.0)
    coverage.proc.send_signal(signal.SIGINT)
    coverage.proc.wait(timeout=10)
    result = json.loads((tmp_path / "latest" / "coverage.json").read_text())
    assert result["complete"] is False and 0 < result["sim_duration_s"] < 600


def _drive(hole: tuple[float, float] | None) -> dict:
    """A robot crossing simple at 0.8 m/s for 10 s, its poses missing over ``hole``,
    scored as the trial runner and the live evaluator score it (through the node)."""
    node = EvaluatorNode(CoverageTrial(load_world("simple"),
                                       CoverageConfig(duration_s=30.0, headings=8)), "coverage")
    for k in range(101):
        t = k * 0.1
        if hole is None or not hole[0] <= t < hole[1]:
            node.receive(keys.POSE, m.Pose(t=t, x=-4.0 + 0.8 * t, y=0.0, yaw=0.0, vx=0.8,
                                           vy=0.0, wz=0.0, run="a"))
    return node.result()


def test_a_hole_in_the_poses_is_counted_and_never_swept_across() -> None:
    whole, holed = _drive(None), _drive((4.0, 4.8))
    assert whole["gaps"] == {"count": 0, "total_s": 0.0, "lost": 0}
    assert holed["gaps"]["count"] == 1 and holed["gaps"]["total_s"] == pytest.approx(0.9)
    assert holed["distance_m"] == pytest.approx(whole["distance_m"] - 0.72, abs=1e-6)
    assert holed["swept_pct"] < whole["swept_pct"]  # the 0.72 m in the hole is not floor
    assert "valid" not in holed  # 0.9 s is under the 1 s that makes a trial invalid


def test_gaps_adding_up_to_more_than_a_second_make_the_trial_invalid() -> None:
    result = _drive((3.0, 6.0))
    assert result["valid"] is False and "no pose for 3.10 s" in result["invalid_reason"]


def test_a_result_that_cannot_be_written_goes_to_the_fallback_folder_or_ends_the_run(
        tmp_path, monkeypatch, caplog) -> None:
    import argparse
    import json
    import tempfile

    from services.evaluator.live import save
    blocked = tmp_path / "results"
    blocked.write_text("a file where the results folder should be\n")
    monkeypatch.setattr(tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    args = argparse.Namespace(out=str(blocked / "live"), name="coverage")
    save(args, "run1", {"swept_pct": 12.5}, {".png": b"png"})
    [folder] = (tmp_path / "tmp").glob("zencomp-results-*/*-run1")
    assert json.loads((folder / "coverage.json").read_text())["swept_pct"] == 12.5
    assert (folder / "coverage.png").read_bytes() == b"png"
    assert "cannot write the result under" in caplog.text
    (tmp_path / "tmp").rename(tmp_path / "tmp-kept")
    (tmp_path / "tmp").write_text("the fallback is blocked too\n")
    from shared.config import ConfigError
    with pytest.raises(ConfigError, match="it is lost"):  # exit 2: zencomp up never restarts
        save(args, "run2", {"swept_pct": 1.0}, {})
