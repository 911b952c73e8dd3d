"""Typed configs from flags, the one home of each constant, and honest errors."""

from __future__ import annotations

import argparse
import logging
import math
import subprocess
import sys
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.lidar.model import LidarConfig
from shared.bus.service import run_service
from shared.config import ConfigError, add_config_flags, check_numbers, config_from_flags, doc
from shared.geometry import Pose2D
from shared.robot import RobotConfig
from shared.schedule import CONTROL_PERIOD_S, PeriodSchedule
from tests.conftest import ROOT


@dataclass(frozen=True)
class Example:
    rate_hz: float = doc(10.0, "how often")
    count: int = doc(3, "how many")
    mode: str = doc("fast", "which way")
    enabled: bool = doc(False, "whether at all")

    def __post_init__(self) -> None:
        check_numbers(self)


def parse(cls: type, argv: list[str], **kwargs) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_config_flags(parser, cls, **kwargs)
    return parser.parse_args(argv)


@given(st.floats(0.001, 1e6), st.integers(1, 10_000), st.sampled_from(["fast", "slow"]),
       st.booleans())
def test_flags_round_trip_a_config(rate: float, count: int, mode: str, enabled: bool) -> None:
    config = Example(rate, count, mode, enabled)
    argv = ["--rate-hz", repr(rate), "--count", str(count), "--mode", mode,
            "--enabled", str(enabled).lower()]
    assert config_from_flags(parse(Example, argv), Example) == config


def test_flag_defaults_environment_and_aliases(monkeypatch) -> None:
    assert config_from_flags(parse(Example, []), Example) == Example()
    monkeypatch.setenv("EXAMPLE_RATE", "25")
    args = parse(Example, ["--n", "7"], env={"rate_hz": "EXAMPLE_RATE"},
                 aliases={"count": "--n"})
    assert config_from_flags(args, Example) == Example(rate_hz=25.0, count=7)
    with pytest.raises(ConfigError, match=r"Example.rate_hz must be a finite number > 0"):
        config_from_flags(parse(Example, ["--rate-hz", "-1"]), Example)


def test_every_lidar_field_is_a_flag() -> None:
    args = parse(LidarConfig, ["--horizontal-samples", "120", "--min-point-z-m", "0.1"])
    config = config_from_flags(args, LidarConfig)
    assert config == LidarConfig(horizontal_samples=120, min_point_z_m=0.1)
    assert LidarConfig().rate_hz == 1.0 / CONTROL_PERIOD_S


def test_a_configuration_error_exits_2_and_a_bug_keeps_its_traceback(caplog) -> None:
    def bad_setting(stop) -> None:
        raise ConfigError("--rate-hz must be > 0")

    def bug(stop) -> None:
        raise ValueError("an index went wrong")

    with caplog.at_level(logging.ERROR):
        assert run_service("INFO", bad_setting) == 2
    assert "--rate-hz must be > 0" in caplog.text
    with pytest.raises(ValueError, match="an index went wrong"):
        run_service("INFO", bug)


@pytest.mark.parametrize("argv, message", [
    (["trial", "--preset", "fastest"], "controller 'sweep' has no preset 'fastest'"),
    (["trial", "--world", "box3"], "did you mean"),
    (["campaign", "--worlds", "simple", "--presets", "paper,fnal"], "no preset 'fnal'"),
])
def test_cli_reports_bad_settings_as_usage_errors(argv: list[str], message: str) -> None:
    proc = subprocess.run([sys.executable, "-m", "services", *argv], cwd=ROOT, text=True,
                          capture_output=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_circumscribed_radius_covers_the_whole_body() -> None:
    robot = RobotConfig()
    corners = robot.footprint(Pose2D(0.0, 0.0, 0.7))
    assert robot.circumscribed_radius_m == pytest.approx(np.linalg.norm(corners, axis=1).max())
    assert 0.348 < robot.circumscribed_radius_m < 0.35


def slots(times: list[float], period_s: float) -> list[float]:
    schedule = PeriodSchedule(period_s)
    return [t for t in times if schedule.due(t)]


@given(st.integers(1, 12), st.integers(1, 600))
def test_schedule_picks_the_first_time_of_each_slot(ticks_per_period: int, n: int) -> None:
    tick_s = CONTROL_PERIOD_S / ticks_per_period
    times = [k * tick_s for k in range(n)]
    due = slots(times, CONTROL_PERIOD_S)
    assert due == times[::ticks_per_period]
    if times[-1] >= CONTROL_PERIOD_S:  # after a restart (time back to 0) it starts afresh
        assert slots(times + times, CONTROL_PERIOD_S) == due + due


def test_schedule_with_irregular_times_never_runs_twice_in_a_slot() -> None:
    rng = np.random.default_rng(5)
    times = np.cumsum(rng.uniform(0.001, 0.07, 2000)).tolist()
    due = slots(times, 0.1)
    assert len({math.floor(t / 0.1 + 1e-9) for t in due}) == len(due)
    assert len(due) == len({math.floor(t / 0.1 + 1e-9) for t in times})
