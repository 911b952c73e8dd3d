"""The sweeping FSM on synthetic scans: every transition, both presets, turn directions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.controller.sweep import (
    FINAL,
    PAPER,
    PRESETS,
    SweepController,
    SweepParams,
    _nearest,
    nearest_points,
)
from shared.lidar_filters import METRICS, azimuth, preprocess

Z_M = 0.3


def blob(bearing_rad: float, range_m: float) -> np.ndarray:
    """A small obstacle (5 points, 4 cm apart) so the isolation filter keeps it."""
    offsets = np.linspace(-0.08, 0.08, 5)
    c, s = math.cos(bearing_rad), math.sin(bearing_rad)
    pts = [(range_m * c - o * s, range_m * s + o * c, Z_M) for o in offsets]
    return np.array(pts)


def ring(range_m: float = 3.0) -> np.ndarray:
    """Walls all around at ``range_m`` (a dense circle)."""
    a = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    return np.stack([range_m * np.cos(a), range_m * np.sin(a), np.full_like(a, Z_M)], axis=1)


def scene(*parts: np.ndarray) -> np.ndarray:
    return np.vstack(parts)


def make(preset: SweepParams, state: str = "SPIRAL", seed: int = 0) -> SweepController:
    ctl = SweepController(preset, np.random.default_rng(seed))
    ctl.state = state
    return ctl


@pytest.mark.parametrize("preset", [PAPER, FINAL], ids=["paper", "final"])
def test_spiral_grows_clockwise_within_its_limits(preset: SweepParams) -> None:
    ctl = make(preset)
    d = ctl.step(ring(3.0))
    assert d.state == "SPIRAL" and d.vy == 0.0
    assert d.vx == pytest.approx(preset.spiral_v0_mps + preset.spiral_v_step_mps)
    assert d.wz < 0  # the original's positive (clockwise) spiral
    speeds, rates = [d.vx], [-d.wz]
    for _ in range(400):
        d = ctl.step(ring(3.0))
        speeds.append(d.vx)
        rates.append(-d.wz)
    assert all(b >= a for a, b in zip(speeds, speeds[1:], strict=False))
    assert all(b <= a for a, b in zip(rates, rates[1:], strict=False))
    assert max(speeds) == pytest.approx(preset.spiral_v_max_mps)
    if preset is PAPER:  # 3.0 rad/s minus 0.01 per cycle, floored at 0
        assert rates[10] == pytest.approx(3.0 - 0.11)
        assert rates[-1] == 0.0
    else:  # 1.8 rad/s times 0.994 per cycle
        assert rates[10] == pytest.approx(1.8 * 0.994 ** 11)


@pytest.mark.parametrize("preset, reset", [(PAPER, (0.1, 4.0)), (FINAL, (0.6, 1.8))],
                         ids=["paper", "final"])
def test_spiral_exits_to_turn_on_any_close_point_and_resets(preset, reset) -> None:
    ctl = make(preset)
    for _ in range(20):
        ctl.step(ring(3.0))
    d = ctl.step(scene(ring(3.0), blob(math.pi, 0.5)))  # close point *behind*
    assert (d.state, d.vx, d.wz) == ("TURN", 0.0, 0.0)
    assert (ctl.spiral_v_mps, ctl.spiral_w_radps) == reset


@pytest.mark.parametrize("preset", [PAPER, FINAL], ids=["paper", "final"])
@pytest.mark.parametrize("bearing, sign", [(0.4, -1), (-0.4, +1)], ids=["left", "right"])
def test_turn_rotates_away_from_the_obstacle(bearing: float, sign: int,
                                             preset: SweepParams) -> None:
    ctl = make(preset, "TURN")
    d = ctl.step(scene(ring(3.0), blob(bearing, 0.5)))
    assert d.state == "TURN" and d.vx == 0.0
    assert d.wz == pytest.approx(sign * preset.turn_slow_radps)  # left -> clockwise


@pytest.mark.parametrize("preset", [PAPER, FINAL], ids=["paper", "final"])
def test_turn_exit_picks_next_state_and_next_turn_speed_at_random(preset: SweepParams) -> None:
    states, speeds = [], []
    for seed in range(400):
        ctl = make(preset, "TURN", seed)
        d = ctl.step(ring(3.0))  # front clear (> 0.7 m)
        states.append(d.state)
        speeds.append(ctl.turn_rot_radps)
        assert d.vx == preset.max_adv_mps and d.wz == 0.0
        blocked = ctl.__class__(preset, ctl.rng, state="TURN")
        blocked.turn_rot_radps = ctl.turn_rot_radps
        assert abs(blocked.step(scene(ring(3.0), blob(0.3, 0.5))).wz) == ctl.turn_rot_radps
    assert set(states) == {"FORWARD", "FOLLOW_WALL"}
    assert 0.4 < states.count("FOLLOW_WALL") / len(states) < 0.6
    assert set(speeds) == {0.6, 3.0}
    assert 0.22 < speeds.count(3.0) / len(speeds) < 0.38  # 30 % fast turns


@pytest.mark.parametrize("preset", [PAPER, FINAL], ids=["paper", "final"])
def test_turn_that_stays_blocked_forces_a_clockwise_escape_until_clear(
        preset: SweepParams) -> None:
    ctl = make(preset, "TURN")
    blocked = scene(ring(3.0), blob(-0.3, 0.5))  # obstacle on the right: normal turn is CCW
    outputs = [ctl.step(blocked).wz for _ in range(120)]
    assert all(w == pytest.approx(preset.turn_slow_radps) for w in outputs[:99])
    assert all(w == -preset.stuck_rot_radps for w in outputs[99:])
    ctl.step(ring(3.0))  # clears: counter resets
    assert ctl.stuck == 0
    ctl.state = "TURN"
    assert ctl.step(blocked).wz == pytest.approx(ctl.turn_rot_radps)


@pytest.mark.parametrize("preset", [PAPER, FINAL], ids=["paper", "final"])
def test_forward_speed_law_and_brake_into_turn(preset: SweepParams) -> None:
    ctl = make(preset, "FORWARD")
    # v = min(V_max, (d - T_min) V_max / (D_T - T_min)) exceeds V_max whenever d > D_T,
    # so FORWARD always runs at V_max, in the original as here
    for range_m in (0.62, 0.9, 1.9):
        d = make(preset, "FORWARD").step(scene(ring(3.0), blob(0.0, range_m)))
        assert (d.state, d.vx, d.wz) == ("FORWARD", preset.max_adv_mps, 0.0)
    d = ctl.step(scene(ring(3.0), blob(0.0, 0.4)))
    brake = min(100.0, (0.6 - 0.4) * 100.0 / 0.55)
    assert (d.state, d.vx) == ("TURN", 0.0)
    assert d.wz == pytest.approx(-brake / 2, rel=1e-3)


def test_forward_returns_to_spiral_when_far_paper_frontal_final_all() -> None:
    far_front_near_side = scene(ring(3.0), blob(math.pi / 2, 1.0))
    assert make(PAPER, "FORWARD").step(far_front_near_side).state == "SPIRAL"
    assert make(FINAL, "FORWARD").step(far_front_near_side).state == "FORWARD"
    assert make(FINAL, "FORWARD").step(ring(3.0)).state == "SPIRAL"


@pytest.mark.parametrize("preset, cases", [
    (PAPER, [(0.65, +1, ("FOLLOW_WALL", 0.15, 0.0)), (0.9, +1, ("FOLLOW_WALL", 0.15, 0.2)),
             (0.9, -1, ("FOLLOW_WALL", 0.15, -0.2)), (0.55, +1, ("FOLLOW_WALL", 0.15, -0.2)),
             (0.55, -1, ("FOLLOW_WALL", 0.15, 0.2)), (0.605, +1, ("FOLLOW_WALL", 0.15, 0.0)),
             (0.45, +1, ("FORWARD", 0.6, 0.0))]),
    (FINAL, [(0.7, +1, ("FOLLOW_WALL", 0.55, 0.0)), (0.9, +1, ("FOLLOW_WALL", 0.27, 1.5)),
             (0.9, -1, ("FOLLOW_WALL", 0.27, -1.5)), (0.55, +1, ("FOLLOW_WALL", 0.27, -2.2)),
             (0.55, -1, ("FOLLOW_WALL", 0.27, 2.2)), (0.45, -1, ("FORWARD", 0.6, 0.0))]),
], ids=["paper", "final"])
def test_follow_wall_bands_and_steering(preset: SweepParams, cases) -> None:
    for range_m, side, expected in cases:
        wall = blob(side * math.pi / 2, range_m)  # wall beside the robot (+1 = left)
        d = make(preset, "FOLLOW_WALL").step(scene(ring(3.0), wall))
        assert (d.state, d.vx, d.wz) == pytest.approx(expected), (range_m, side)


def test_an_isolated_point_is_not_an_obstacle() -> None:
    lone = np.array([[0.4, 0.0, Z_M]])
    assert make(PAPER).step(scene(ring(3.0), lone)).state == "SPIRAL"


def test_same_seed_same_decisions() -> None:
    rng = np.random.default_rng(5)
    scans = [scene(ring(rng.uniform(0.5, 3.0)), blob(rng.uniform(-3, 3), rng.uniform(0.3, 2)))
             for _ in range(300)]
    runs = []
    for _ in range(2):
        ctl = make(FINAL, seed=11)
        runs.append([ctl.step(s) for s in scans])
    assert runs[0] == runs[1]
    assert len({d.state for d in runs[0]}) >= 3


def test_presets_and_validation() -> None:
    assert set(PRESETS) == {"paper", "final"}
    assert FINAL.max_adv_mps == PAPER.max_adv_mps == 0.8
    assert FINAL.brake_max == 100.0 and FINAL.min_threshold_m == 0.05
    with pytest.raises(ValueError):
        SweepParams(turn_fast_prob=1.5)
    with pytest.raises(ValueError):
        SweepParams(turn_trigger_m=-1.0)


@st.composite
def scans_with_specks(draw) -> np.ndarray:
    """A wall (points close along the array) plus lone points and pairs of points close to
    each other but not along the array, at ranges below, equal to and above the wall's,
    ahead and to the side: the cases where isolation decides which point is nearest."""
    wall_m = draw(st.sampled_from([0.8, 1.5, 3.0, 12.2]))  # the last beyond the range cap
    a0 = draw(st.floats(-3.0, 2.0))
    arc = np.arange(a0, a0 + draw(st.floats(0.05, 1.0)), 0.004)
    polar = [(wall_m, a) for a in arc]
    ranges = st.sampled_from([wall_m - 0.5, wall_m - 0.01, wall_m, wall_m + 0.3, 11.99, 12.5])
    bearings = st.sampled_from([0.0, 0.2, -0.25, 0.6, 1.2, -2.0]) | st.floats(-3.1, 3.1)
    for _ in range(draw(st.integers(0, 6))):
        r, a = draw(ranges), draw(bearings)
        polar.append((r, a))
        if draw(st.booleans()):  # a partner within 0.2 m, with a far point between them
            polar += [(r + 0.05, a + 0.06), (r + 4.0, a + 0.03)]
    return np.array([(r * math.cos(a), r * math.sin(a), 0.2) for r, a in polar])


@settings(max_examples=300)
@given(scans_with_specks(), st.sampled_from(sorted(PRESETS)))
def test_the_nearest_points_are_those_of_the_fully_filtered_scan(cloud, preset: str) -> None:
    # the controller computes each distance once and checks isolation only where it can
    # change the nearest points; its nearest points overall and ahead must be those of
    # the whole original pipeline
    params = PRESETS[preset]
    full = preprocess(cloud, params.range_max_m, params.bin_rad, params.isolation_radius_m,
                      params.range_metric)
    ranges, bearings = METRICS[params.range_metric](full), azimuth(full)
    ahead = np.abs(bearings) < params.frontal_half_angle_rad
    expected = (_nearest(ranges, bearings), _nearest(ranges, bearings, ahead))
    assert nearest_points(cloud, params) == expected


@pytest.mark.parametrize("preset", [PAPER, FINAL], ids=["paper", "final"])
@pytest.mark.parametrize("state", ["SPIRAL", "TURN", "FORWARD", "FOLLOW_WALL"])
@settings(max_examples=60, deadline=None)
@given(bearing=st.floats(-math.pi, math.pi), range_m=st.floats(0.05, 5.0),
       walls_m=st.floats(0.3, 6.0))
def test_every_command_fits_the_key_table_in_every_state(preset, state, bearing, range_m,
                                                         walls_m) -> None:
    """The hard brake in FORWARD asked for up to 50 rad/s; the wire carries +-20."""
    from shared.wire import SPEED_MAX_MPS, YAW_RATE_MAX_RADPS
    d = make(preset, state).step(scene(ring(walls_m), blob(bearing, range_m)))
    assert abs(d.wz) <= YAW_RATE_MAX_RADPS and abs(d.vx) <= SPEED_MAX_MPS and d.vy == 0.0
