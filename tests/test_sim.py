"""PyBullet simulation of the OmniRobot: walls stop it, limits hold, odometry drifts sanely."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.sim.simulator import SimConfig, Simulator
from shared.geometry import Pose2D, convex_overlap_depth
from shared.robot import Twist
from shared.world_loader import load_world

TICK_S = 1 / 60


def drive(sim: Simulator, twist: Twist, seconds: float, source: str = "auto",
          cmd_period_s: float = 0.1) -> list:
    """Send ``twist`` every ``cmd_period_s`` (like a 10 Hz controller) and tick."""
    states, every = [], round(cmd_period_s / TICK_S)
    for i in range(round(seconds / TICK_S)):
        if i % every == 0:
            sim.command(source, twist)
        states.append(sim.tick())
    return states


def idle(sim: Simulator, seconds: float) -> list:
    return [sim.tick() for _ in range(round(seconds / TICK_S))]


def max_penetration(sim: Simulator, pose: Pose2D) -> float:
    body = sim.config.robot.footprint(pose)
    return max(convex_overlap_depth(body, poly) for _, poly in sim.world.obstacles())


@pytest.mark.parametrize("twist, start", [
    (Twist(1.5, 0.0, 0.0), Pose2D(3.0, 0.0, 0.0)),            # head-on into the east wall
    (Twist(0.0, 1.5, 0.0), Pose2D(0.0, 1.0, 0.0)),            # sideways into the north wall
    (Twist(1.0, 0.0, 0.0), Pose2D(-3.0, -1.5, -2.5)),         # at an angle into a corner
    (Twist(1.2, 0.0, 0.8), Pose2D(4.0, -1.0, 0.0)),           # turning while pushing
])
@pytest.mark.parametrize("physics_hz", [120, 240])  # the fast and the reference engine
def test_driving_at_a_wall_stops_at_the_wall(twist: Twist, start: Pose2D,
                                             physics_hz: int) -> None:
    with Simulator(load_world("simple"), SimConfig(physics_hz=physics_hz), start=start) as sim:
        states = drive(sim, twist, 6.0)
        depths = [max_penetration(sim, s.pose) for s in states]
        # measured at the impact (up to 1.5 m/s): 1.0-4.0 mm at 120 Hz, 2.3-4.9 mm at 240 Hz;
        # 10 micrometres once resting at both
        assert max(depths) <= 0.006, f"footprint {max(depths) * 1000:.1f} mm inside a wall"
        assert max(depths[-30:]) <= 2e-5, f"resting {max(depths[-30:]) * 1e6:.0f} um deep"
        assert states[-1].contacts >= 1
        first = next(s for s in states if s.contact_xy is not None)
        assert sim.world.clearance(np.array([first.contact_xy]))[0] < 0.02


def test_robot_stops_at_a_box_and_reports_the_contact_once() -> None:
    world = load_world("box1")  # box at (3.95, 0.2), 0.6 m
    with Simulator(world, start=Pose2D(2.0, 0.2, 0.0)) as sim:
        states = drive(sim, Twist(0.8, 0.0, 0.0), 5.0)
    final = states[-1]
    front = final.pose.x + sim.config.robot.body_offset_x_m + sim.config.robot.length_m / 2
    assert front == pytest.approx(3.95 - 0.3, abs=0.01)
    assert final.contacts == 1
    assert final.velocity.vx == pytest.approx(0.0, abs=1e-3)


def test_real_motion_respects_acceleration_and_speed_limits() -> None:
    with Simulator(load_world("simple"), start=Pose2D(-4.0, 0.0, 0.0)) as sim:
        states = drive(sim, Twist(3.0, 0.0, 0.0), 2.0)
    vx = np.array([0.0] + [s.velocity.vx for s in states])
    assert np.max(np.diff(vx)) <= 2.0 * TICK_S * 1.02  # the base's documented 2 m/s²
    assert vx.max() <= 1.5 * 1.001                   # and 1.5 m/s
    assert vx[-1] == pytest.approx(1.5, rel=1e-3)
    # speed rises gradually: after 0.25 s it is about 0.5 m/s, not 1.5
    assert vx[15] == pytest.approx(0.5, abs=0.05)


@pytest.mark.parametrize("source, standing_by_s", [("auto", 0.45), ("teleop", 0.70)])
def test_watchdog_stops_the_robot_after_commands_go_quiet(source: str,
                                                          standing_by_s: float) -> None:
    """At top speed, then silence: full speed until the source's timeout, standing 0.19 s on."""
    with Simulator(load_world("simple"), start=Pose2D(-4.0, 0.0, 0.0)) as sim:
        drive(sim, Twist(1.5, 0.0, 4.0), 1.5, source=source)
        last_cmd_t = sim.t - TICK_S * 5  # the last command of drive()
        states = idle(sim, 1.5)
    timeout_s = 0.25 if source == "auto" else 0.5  # the documented timeouts
    # measured: standing 0.45 s (auto) and 0.70 s (teleop) after the last command
    stop_by = last_cmd_t + timeout_s + 0.1875 + TICK_S  # and the 0.19 s to brake
    standing = next(s.t for s in states
                    if abs(s.velocity.vx) < 1e-3 and abs(s.velocity.wz) < 1e-3) - last_cmd_t
    assert timeout_s < standing <= standing_by_s + TICK_S
    for s in states:
        if s.t < last_cmd_t + timeout_s - 1e-9:
            assert (s.velocity.vx, s.velocity.wz) == pytest.approx((1.5, 4.0), abs=1e-3)
        if s.t >= stop_by:
            assert abs(s.velocity.vx) < 1e-3 and abs(s.velocity.wz) < 1e-3
    vx = np.array([s.velocity.vx for s in states])
    wz = np.array([s.velocity.wz for s in states])
    # braking at the brake limits, not faster (the physics follows the base exactly)
    assert np.diff(vx).min() / TICK_S >= -8.0 * 1.01   # 8 m/s²
    assert np.diff(wz).min() / TICK_S >= -24.0 * 1.01  # 24 rad/s²
    assert np.diff(vx).min() / TICK_S <= -8.0 * 0.99


def test_turning_respects_the_angular_speed_and_acceleration_limits() -> None:
    with Simulator(load_world("simple")) as sim:
        states = drive(sim, Twist(0.0, 0.0, 9.0), 1.5)  # asks for more than the limit
    wz = np.array([0.0] + [s.velocity.wz for s in states])
    # measured: 4.00005 rad/s at most, rising at 8.0 rad/s^2
    assert wz.max() == pytest.approx(4.0, abs=1e-3)
    assert np.diff(wz).max() / TICK_S == pytest.approx(8.0, rel=0.01)
    assert wz[30] == pytest.approx(8.0 * 0.5, abs=0.15)
    assert math.hypot(states[-1].pose.x, states[-1].pose.y) < 1e-3  # turning on the spot


def test_malformed_or_absent_commands_never_move_the_robot() -> None:
    with Simulator(load_world("simple")) as sim:
        with pytest.raises(ValueError):
            sim.command("auto", Twist(math.inf, 0.0, 0.0))
        states = idle(sim, 1.0)
    assert all(s.pose == Pose2D(0.0, 0.0, 0.0) for s in states)


def test_teleop_overrides_auto_while_fresh() -> None:
    with Simulator(load_world("simple")) as sim:
        for i in range(60):  # 1 s: auto forward, teleop to the left, both at 10 Hz
            if i % 6 == 0:
                sim.command("auto", Twist(1.0, 0.0, 0.0))
                sim.command("teleop", Twist(0.0, 0.5, 0.0))
            state = sim.tick()
        assert state.pose.x == pytest.approx(0.0, abs=1e-4)
        assert state.pose.y > 0.3
        drive(sim, Twist(1.0, 0.0, 0.0), 1.0)  # teleop silent: auto takes over after 0.5 s
        state = sim.tick()
    assert state.pose.x > 0.2


def test_odometry_drifts_within_its_model() -> None:
    errors = []
    for seed in range(8):
        with Simulator(load_world("simple"), seed=seed, start=Pose2D(-4.0, -1.5, 0.3)) as sim:
            drive(sim, Twist(0.8, 0.1, 0.25), 8.0)
            final = sim.tick()
            travelled = 8.0 * math.hypot(0.8, 0.1)
            scale = sim.odometry.scale
            truth = sim.start.inverse().compose(final.pose)
            odom = final.odom_pose
            err = math.hypot(odom.x - truth.x, odom.y - truth.y)
            errors.append(err)
            # bounded by the model: scale error plus ~4 sigma of the random walk and heading drift
            sigma = sim.config.odometry
            bound = (travelled * float(np.abs(scale - 1).max()) * 3
                     + 4 * sigma.linear_noise_m_per_sqrt_m * math.sqrt(travelled)
                     + travelled * (abs(scale[2] - 1) * 2.0 + 4 * 0.005 * math.sqrt(travelled)))
            assert err <= bound
            assert err <= 0.05 * travelled
    assert min(errors) > 0.0  # it does drift
    assert len(set(errors)) == len(errors)  # and differently per seed


def test_same_seed_and_commands_give_the_same_trajectory_bit_for_bit() -> None:
    def trajectory(seed: int) -> np.ndarray:
        with Simulator(load_world("box2"), seed=seed, start=Pose2D(-3.0, -1.0, 0.4)) as sim:
            rows = []
            for k in range(300):
                if k % 6 == 0:
                    sim.command("auto", Twist(1.2, 0.3 * math.sin(k / 20), 1.5 * math.cos(k / 30)))
                s = sim.tick()
                rows.append((s.t, *s.pose.to_xyt(), *s.odom_pose.to_xyt(), s.contacts))
            return np.array(rows)

    a, b, c = trajectory(5), trajectory(5), trajectory(6)
    assert np.array_equal(a, b)
    assert np.array_equal(a[:, :4], c[:, :4])      # truth does not depend on the seed
    assert not np.array_equal(a[:, 4:7], c[:, 4:7])  # odometry noise does


def test_sim_config_is_validated() -> None:
    with pytest.raises(ValueError, match="multiple"):
        SimConfig(physics_hz=240, tick_hz=70)


def test_quiet_ticks_change_nothing_and_still_report_a_contact() -> None:
    # ticking quietly (no state built) between full ticks, as lock-step trials do, must
    # leave the physics, contacts and odometry exactly as ticking fully would
    start, twist = Pose2D(3.8, -1.0, 0.0), Twist(1.0, 0.1, 0.2)   # turning into a wall
    with Simulator(load_world("simple"), seed=4, start=start) as full, \
            Simulator(load_world("simple"), seed=4, start=start) as quiet:
        reported = []
        for i in range(round(4.0 / TICK_S)):
            if i % 6 == 0:
                full.command("auto", twist)
                quiet.command("auto", twist)
            a, b = full.tick(), quiet.tick(quiet=i % 6 != 5)
            if i % 6 == 5:
                assert b == a
            elif b is not None:
                reported.append(i)
                assert b == a and b.contact_xy is not None
            if a.contact_xy is not None and i % 6 != 5:
                assert i in reported
        assert a.contacts >= 1 and reported


def test_odometry_off_leaves_the_truth_and_the_contacts_as_they_were() -> None:
    start, twist = Pose2D(3.5, -1.0, 0.3), Twist(1.2, 0.2, 0.8)
    with Simulator(load_world("simple"), seed=4, start=start) as on, \
            Simulator(load_world("simple"), seed=4, start=start) as off:
        off.odometry_on = False
        a, b = drive(on, twist, 3.0), drive(off, twist, 3.0)
    assert [(s.pose, s.velocity, s.contacts) for s in a] == \
        [(s.pose, s.velocity, s.contacts) for s in b]
    assert b[-1].odom_pose == Pose2D.identity() != a[-1].odom_pose
