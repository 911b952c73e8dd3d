"""Controller plug-ins: from a file, in lock-step trials, campaigns, live, and when they fail."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import msgpack
import pytest
import zenoh

from services.core.plugins import load_class, parse_ref
from services.trials.campaign import run_campaign
from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import CampaignSpec, TrialSpec
from shared.config import ConfigError
from tests.conftest import ROOT, client_config

SWEEP_COPY = '''
from services.controller.sweep import PRESETS, SweepPlugin


class CopiedSweep:
    """The built-in sweep, loaded from a user's file."""

    needs = ("lidar",)

    def __init__(self, config, rng):
        self.inner = SweepPlugin(PRESETS[config.get("preset", "paper")], rng)

    def step(self, obs):
        return self.inner.step(obs)
'''

FAULTY = '''
import math


class Faulty:
    needs = ("lidar", "odom")

    def __init__(self, config, rng):
        self.mode = config.get("mode", "raise")

    def step(self, obs):
        if obs.t < 2.0:
            return (0.3, 0.0, 0.0)
        if self.mode == "raise":
            return 1 / 0
        if self.mode == "nan":
            return (math.nan, 0.0, 0.0)
        return (0.0, 0.0, 500.0)  # degrees per second by mistake


class Slow:
    needs = ("lidar",)

    def __init__(self, config, rng):
        pass

    def step(self, obs):
        import time
        time.sleep(0.12)
        return (0.0, 0.0, 0.0)
'''


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_a_plugin_file_gives_the_same_trial_as_the_built_in(tmp_path) -> None:
    path = write(tmp_path, "copied.py", SWEEP_COPY)
    config = write(tmp_path, "final.toml", 'preset = "final"\n')
    built_in = run_trial(TrialSpec(world="box2", seed=4, preset="final", duration_s=40.0))
    plugin = run_trial(TrialSpec(world="box2", seed=4, preset="final", duration_s=40.0,
                                 controller=f"{path}:CopiedSweep",
                                 controller_config=str(config)))
    assert plugin["trial_id"] == "coverage-box2-CopiedSweep-s4"
    same = {k: v for k, v in deterministic_part(plugin).items()
            if k not in ("trial_id", "controller", "controller_config")}
    assert same == {k: v for k, v in deterministic_part(built_in).items() if k != "trial_id"}
    assert plugin["distance_m"] > 1.0
    assert plugin["controller_timing"]["steps"] == 401  # t = 0, 0.1, ..., 40


@pytest.mark.parametrize(("mode", "message"), [
    ("raise", "Faulty.step raised ZeroDivisionError at t=2.00 s"),
    ("nan", "Faulty.step returned vx=nan m/s"),
    ("degrees", "Faulty.step returned wz=500.0 rad/s: it must be finite and within"),
])
def test_a_failing_plugin_ends_its_trial_as_failed_with_the_reason(tmp_path, mode,
                                                                    message) -> None:
    path = write(tmp_path, "faulty.py", FAULTY)
    config = write(tmp_path, "mode.toml", f'mode = "{mode}"\n')
    result = run_trial(TrialSpec(world="box1", seed=0, duration_s=10.0,
                                 controller=f"{path}:Faulty", controller_config=str(config)))
    assert result["failed"] is True and message in result["error"]
    assert result["failed_at_s"] == pytest.approx(2.0, abs=0.06)
    if mode == "raise":
        assert "faulty.py" in result["traceback"] and "ZeroDivisionError" in result["traceback"]


def test_a_campaign_goes_on_past_failed_trials_and_ranks_the_rest(tmp_path) -> None:
    path = write(tmp_path, "faulty.py", FAULTY)
    spec = CampaignSpec(worlds=("box1",), trials=2, seed=3, duration_s=8.0,
                        controllers=(("", "paper"), (f"{path}:Faulty", "")))
    results = run_campaign(spec, tmp_path / "out", workers=1)
    assert len(results) == 4
    assert [bool(r.get("failed")) for r in results] == [False, False, True, True]
    lines = (tmp_path / "out" / "trials.jsonl").read_text().splitlines()
    assert sorted(json.loads(x)["trial_id"] for x in lines) == sorted(r["trial_id"]
                                                                       for r in results)
    board = (tmp_path / "out" / "scoreboard.md").read_text()
    assert "| box1 | 1 | sweep:paper | 2 | 0 |" in board
    assert "| Faulty | 2 | 2 | nan |" in board
    assert (tmp_path / "out" / "scoreboard.png").stat().st_size > 1000


def test_a_slow_plugin_is_reported_with_its_time_per_step(tmp_path) -> None:
    path = write(tmp_path, "faulty.py", FAULTY)
    result = run_trial(TrialSpec(world="box1", seed=0, duration_s=0.5,
                                 controller=f"{path}:Slow"))
    timing = result["controller_timing"]
    assert timing["slower_than_period"] and timing["ms_per_step_mean"] >= 120


def test_bad_references_name_the_file_and_the_fix(tmp_path) -> None:
    path = write(tmp_path, "faulty.py", FAULTY)
    with pytest.raises(ConfigError, match="no file"):
        parse_ref(f"{tmp_path}/missing.py:X")
    with pytest.raises(ConfigError, match="has no class 'Nope'; controller classes there: "
                                          "Faulty, Slow"):
        load_class(str(path), "Nope")
    broken = write(tmp_path, "broken.py", "def step(:\n")
    with pytest.raises(ConfigError, match="broken.py:1"):
        load_class(str(broken), "X")
    with pytest.raises(ConfigError, match="no preset 'fastest'"):
        parse_ref("sweep:fastest")
    with pytest.raises(ConfigError, match="did you mean 'sweep'"):
        parse_ref("swep")


@pytest.mark.integration
def test_the_starter_passes_its_own_test(tmp_path) -> None:
    made = subprocess.run([sys.executable, "-m", "services", "new", "controller", "bouncer",
                           "--dir", str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert made.returncode == 0, made.stderr
    assert (tmp_path / "bouncer.py").exists() and (tmp_path / "test_bouncer.py").exists()
    again = subprocess.run([sys.executable, "-m", "services", "new", "controller", "bouncer",
                            "--dir", str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert again.returncode == 2 and "already exist" in again.stderr
    run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                          str(tmp_path / "test_bouncer.py")], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr
    assert "1 passed" in run.stdout


@pytest.mark.integration
def test_a_plugin_runs_live_with_zencomp_up_and_moves_the_robot(tmp_path, zencomp_up) -> None:
    subprocess.run([sys.executable, "-m", "services", "new", "controller", "live_bouncer",
                    "--dir", str(tmp_path)], cwd=ROOT, check=True, capture_output=True)
    poses: list[dict] = []
    up = zencomp_up("--world", "box1", "--no-viewer", "--controller",
                    f"{tmp_path / 'live_bouncer.py'}:LiveBouncer", "--duration", "6",
                    "--speed", "2", "--results", str(tmp_path / "results"))
    with zenoh.open(client_config(up.endpoint)) as session:  # waits for up's router
        sub = session.declare_subscriber("robot/r0/sim/pose", lambda s: poses.append(
            msgpack.unpackb(s.payload.to_bytes())))
        code = up.wait(90)
        sub.undeclare()
    out = up.output()
    assert code == 0, out
    assert "controller LiveBouncer" in out
    moved = max(abs(p["vx"]) for p in poses)
    assert moved > 0.3, f"the plug-in never drove the robot (max vx {moved})"


def test_the_example_in_docs_is_the_starter_unchanged(tmp_path) -> None:
    from services.cli.scaffold import new_controller
    written = new_controller("wall_bouncer", tmp_path)
    assert written[0].read_text() == (ROOT / "docs" / "examples" / "wall_bouncer.py").read_text()
