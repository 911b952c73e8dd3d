"""The fast engine against the reference one, and the faster filters against the first.

The fast engine steps physics at 120 Hz instead of 240 Hz and casts rays in numpy
(its agreement with PyBullet's ray test is in ``test_casters``). On a scripted path
both engines must visit the same tiles and end within a centimetre of each other.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from services.coverage.evaluator import CoverageEvaluator
from services.coverage.floor import FloorGrid
from services.sim.kinematic import KinematicSimulator
from services.sim.simulator import SimConfig, Simulator
from services.trials.engine import ENGINES, engine
from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import CampaignSpec, TrialSpec
from shared.config import ConfigError
from shared.geometry import Pose2D, points_in_convex_polygon
from shared.lidar_filters import isolation_filter, isolation_filter_kdtree
from shared.robot import Twist
from shared.world_loader import load_world

# a stripe, a turn on the spot, a diagonal, a curve, a slide and a push into the west wall
SCRIPT = [(Twist(1.0, 0.0, 0.0), 5.0), (Twist(0.0, 0.0, 1.5), 1.0), (Twist(0.6, 0.6, 0.0), 2.0),
          (Twist(0.8, 0.0, 0.7), 4.0), (Twist(0.0, -1.0, 0.0), 1.5), (Twist(1.5, 0.0, 0.0), 4.0)]


def scripted_run(physics_hz: int, solver: str = "pybullet"
                 ) -> tuple[CoverageEvaluator, list[Pose2D], int]:
    world = load_world("simple")
    start = Pose2D(-4.0, -1.8, 0.0)
    ev = CoverageEvaluator(world, start)
    poses = []
    kind = KinematicSimulator if solver == "kinematic" else Simulator
    with kind(world, SimConfig(physics_hz=physics_hz), seed=4, start=start) as sim:
        for twist, seconds in SCRIPT:
            for tick in range(round(seconds * sim.config.tick_hz)):
                if tick % 6 == 0:  # a 10 Hz controller
                    sim.command("auto", twist)
                state = sim.tick()
                ev.update(state.t, state.pose)
                poses.append(state.pose)
    return ev, poses, state.contacts


def test_both_engines_visit_the_same_tiles_on_a_scripted_path() -> None:
    fast, fast_poses, fast_contacts = scripted_run(ENGINES["fast"].physics_hz)
    ref, ref_poses, ref_contacts = scripted_run(ENGINES["reference"].physics_hz)
    assert len(fast_poses) == len(ref_poses)
    for a, b in zip(fast.visited, ref.visited, strict=True):
        assert np.array_equal(a, b)
    # measured: 2.8 mm apart at most (the heading is predicted over 2 steps, not 4)
    gap_m = max(a.distance_to(b) for a, b in zip(fast_poses, ref_poses, strict=True))
    assert gap_m < 0.005, f"paths {gap_m * 1000:.1f} mm apart"
    assert fast_contacts == ref_contacts == 1  # the push at the end
    assert fast.swept_pct == pytest.approx(ref.swept_pct, abs=0.2)
    assert fast.distance_m == pytest.approx(ref.distance_m, rel=0.002)
    assert fast.tiles_pct > 12  # the script really crossed the room (16 %)


def test_the_kinematic_engine_visits_the_fast_one_s_tiles_on_the_scripted_path() -> None:
    """Without a solver the body follows the base's setpoint as the motors do; the push into
    the wall ends a skin's width from it instead of a few millimetres in."""
    fast, fast_poses, fast_contacts = scripted_run(120)
    kin, kin_poses, kin_contacts = scripted_run(120, "kinematic")
    gap_m = max(a.distance_to(b) for a, b in zip(fast_poses, kin_poses, strict=True))
    assert gap_m < 0.005, f"paths {gap_m * 1000:.1f} mm apart"
    assert kin_contacts == fast_contacts == 1
    assert kin.swept_pct == pytest.approx(fast.swept_pct, abs=0.2)
    assert kin.distance_m == pytest.approx(fast.distance_m, rel=0.002)


def test_on_a_small_sample_the_kinematic_engine_sweeps_as_the_reference_one() -> None:
    """Five 40 s trials of sweep:final in box1 on each engine: the kinematic engine's mean
    swept floor lies in the reference engine's 95 % interval (bench/engines.py runs the
    full comparison)."""
    import statistics

    from services.trials.scoreboard import interval95

    def swept(name: str) -> list[float]:
        return [run_trial(TrialSpec(world="box1", seed=seed, duration_s=40.0, preset="final",
                                    engine=name))["swept_pct"] for seed in range(5)]

    ref, kin = swept("reference"), swept("kinematic")
    lo, hi = interval95(ref)
    assert lo <= statistics.fmean(kin) <= hi, (ref, kin)
    assert ref != kin  # other trajectories, not the same numbers


def test_a_trial_names_its_engine_and_an_unknown_one_is_refused() -> None:
    assert TrialSpec(world="box1", seed=0).engine == "fast"
    assert TrialSpec(world="box1", seed=0, engine="reference").trial_id.endswith("-reference")
    assert TrialSpec(world="box1", seed=0).trial_id == "coverage-box1-paper-s0"
    specs = CampaignSpec(worlds=("box1",), trials=2, engine="reference").trial_specs()
    assert {s.engine for s in specs} == {"reference"}
    with pytest.raises(ConfigError, match="no engine 'warp'; use one of fast, reference"):
        TrialSpec(world="box1", seed=0, engine="warp")
    assert engine("reference").physics_hz == 240
    assert engine("kinematic").solver == "kinematic" and engine("fast").solver == "pybullet"


def test_each_engine_is_deterministic_and_they_differ_only_in_their_numbers() -> None:
    spec = dict(world="simple", seed=3, duration_s=20.0)
    fast = [run_trial(TrialSpec(**spec)) for _ in range(2)]
    ref = run_trial(TrialSpec(**spec, engine="reference"))
    assert deterministic_part(fast[0]) == deterministic_part(fast[1])
    assert ref["engine"] == "reference" and fast[0]["engine"] == "fast"
    assert set(ref) == set(fast[0])


@settings(max_examples=300, deadline=None)
@given(arrays(np.float32, st.tuples(st.integers(0, 60), st.just(3)),
              elements=st.floats(-3, 3, width=32)),
       st.sampled_from([0.05, 0.2, 0.5]))
def test_the_isolation_filter_keeps_what_the_kd_tree_keeps(points, radius_m) -> None:
    assert np.array_equal(isolation_filter(points, radius_m),
                          isolation_filter_kdtree(points, radius_m))


def test_the_isolation_filter_agrees_on_real_sorted_scans() -> None:
    from services.lidar.model import LidarModel
    from shared.lidar_filters import closest_per_bin, range_cap
    world = load_world("two_rooms")
    rng = np.random.default_rng(5)
    with LidarModel(world, seed=2) as lidar:
        for _ in range(40):
            pose = world.sample_start(rng)
            binned = closest_per_bin(range_cap(lidar.scan(pose)))
            assert np.array_equal(isolation_filter(binned), isolation_filter_kdtree(binned))


@settings(max_examples=300, deadline=None)
@given(st.floats(-4, 4), st.floats(-2, 2), st.floats(-math.pi, math.pi),
       st.floats(0.05, 0.8), st.floats(0.05, 0.8), st.booleans())
def test_the_floor_fill_marks_exactly_the_cells_whose_centres_are_inside(
        x, y, yaw, length_m, width_m, on_centres) -> None:
    grid = FloorGrid(-5.0, -3.0, 0.02, 300, 500)
    if on_centres:  # corners on cell centres: the boundary cases
        x, y = round(x / 0.02) * 0.02 + 0.01, round(y / 0.02) * 0.02 + 0.01
        yaw = 0.0
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * (length_m / 2, width_m / 2)
    poly = local @ np.array([[c, -s], [s, c]]).T + (x, y)
    mask = grid.zeros()
    grid.fill(mask, poly)
    xs, ys = grid.centres()
    assert np.array_equal(mask.astype(bool), points_in_convex_polygon(xs, ys, poly))
