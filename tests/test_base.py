"""Motor-driver logic of the omnidirectional base: mux, watchdog, limits (no physics)."""

from __future__ import annotations

import math

import pytest

from services.sim.omni_base import BaseLimits, OmniBase
from shared.robot import Twist

DT = 1 / 240


def run(base: OmniBase, t0: float, seconds: float, cmd: Twist | None = None,
        cmd_period_s: float = 0.1) -> list[tuple[float, Twist]]:
    """Step the base; with ``cmd``, re-send it every ``cmd_period_s`` as a controller would."""
    out, steps, every = [], round(seconds / DT), round(cmd_period_s / DT)
    for i in range(steps):
        t = t0 + i * DT
        if cmd is not None and i % every == 0:
            base.command("auto", cmd, t)
        out.append((t + DT, base.step(t, DT)))
    return out


def test_acceleration_is_limited_and_speed_reaches_target() -> None:
    base = OmniBase()
    trace = run(base, 0.0, 1.5, cmd=Twist(1.5, 0.0, 3.0))
    vx = [0.0] + [s.vx for _, s in trace]
    wz = [0.0] + [s.wz for _, s in trace]
    assert max(abs(b - a) for a, b in zip(vx, vx[1:], strict=False)) \
        <= 2.0 * DT + 1e-12  # the documented 2 m/s²
    assert max(abs(b - a) for a, b in zip(wz, wz[1:], strict=False)) \
        <= 8.0 * DT + 1e-12  # and 8 rad/s²
    assert trace[round(0.5 / DT) - 1][1].vx == pytest.approx(1.0)  # 2 m/s^2 for 0.5 s
    assert trace[-1][1] == Twist(1.5, 0.0, 3.0)


def test_commands_are_clamped_to_the_speed_disc() -> None:
    base = OmniBase()
    clamped = base.clamp(Twist(3.0, 4.0, -9.0))
    assert (clamped.vx, clamped.vy, clamped.wz) == pytest.approx((0.9, 1.2, -4.0))
    assert base.clamp(Twist(0.3, -0.2, 1.0)) == Twist(0.3, -0.2, 1.0)


def test_teleop_overrides_auto_while_fresh_then_auto_resumes() -> None:
    base = OmniBase()
    base.command("auto", Twist(0.5, 0.0, 0.0), 0.0)
    base.command("teleop", Twist(0.0, 0.3, 0.0), 0.0)
    assert base.active_source(0.1) == "teleop"
    base.command("auto", Twist(0.5, 0.0, 0.0), 0.4)
    assert base.target(0.45) == Twist(0.0, 0.3, 0.0)  # teleop fresh for 0.5 s
    assert base.active_source(0.51) == "auto"
    assert base.target(0.51) == Twist(0.5, 0.0, 0.0)
    assert base.active_source(0.66) is None  # auto fresh for 0.25 s


def test_watchdog_brakes_to_zero_within_stop_time() -> None:
    limits = BaseLimits()
    assert limits.stop_time_s == pytest.approx(0.1875)  # 1.5 m/s at 8 m/s², 4 rad/s at 24
    base = OmniBase(limits)
    run(base, 0.0, 2.0, cmd=Twist(1.5, 0.0, 4.0))
    base.command("auto", Twist(1.5, 0.0, 4.0), 2.0)  # the last command
    trace = run(base, 2.0, 1.0)
    stale_at = 2.0 + 0.25  # the documented autonomous timeout
    moving = [s for t, s in trace if t < stale_at - 1e-9]
    assert all(s.vx == pytest.approx(1.5) for s in moving)
    stopped = [s for t, s in trace if t >= stale_at + 0.1875 + 1e-9]
    assert stopped and all(s.is_zero() for s in stopped)


def test_bad_commands_are_refused() -> None:
    base = OmniBase()
    with pytest.raises(ValueError):
        base.command("auto", Twist(math.nan, 0.0, 0.0), 0.0)
    with pytest.raises(ValueError):
        base.command("joystick", Twist(), 0.0)
    with pytest.raises(ValueError):
        BaseLimits(max_linear_mps=-1.0)
    assert base.step(1.0, DT).is_zero()


def test_stamped_commands_older_than_the_timeout_are_ignored() -> None:
    base = OmniBase()
    assert not base.command("auto", Twist(1.0, 0.0, 0.0), now_s=10.0, stamp_s=9.7)
    assert base.active_source(10.0) is None
    assert base.command("auto", Twist(1.0, 0.0, 0.0), now_s=10.0, stamp_s=9.8)
    assert not base.command("teleop", Twist(1.0, 0.0, 0.0), now_s=10.0, stamp_s=9.4)
    assert base.command("teleop", Twist(0.0, 1.0, 0.0), now_s=10.0, stamp_s=0.0)  # unstamped
    assert base.active_source(10.0) == "teleop"


def test_emergency_stop_latches_until_released_and_then_waits_for_a_command() -> None:
    base = OmniBase()
    run(base, 0.0, 1.0, cmd=Twist(1.0, 0.0, 1.0))
    assert base.setpoint.vx > 0.9
    base.emergency_stop(True)
    trace = run(base, 1.0, 0.5, cmd=Twist(1.0, 0.0, 1.0))  # commands keep coming
    assert trace[-1][1] == Twist(0.0, 0.0, 0.0)
    stopped_at = next(t for t, sp in trace if sp.is_zero())
    assert stopped_at - 1.0 <= 0.1875 + 1e-9
    base.emergency_stop(False)
    assert base.target(1.6) == Twist()  # released, but nothing fresh yet
    trace = run(base, 1.6, 1.0, cmd=Twist(0.5, 0.0, 0.0))
    assert trace[-1][1] == Twist(0.5, 0.0, 0.0)
