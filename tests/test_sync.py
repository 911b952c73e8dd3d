"""Synchronous trials: a controller in another process, with only zenoh and msgpack."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import TrialSpec
from tests.conftest import ROOT

pytestmark = pytest.mark.integration
EXAMPLE = ROOT / "docs" / "examples" / "sync_bouncer.py"

# the example's decide(), as an in-process plug-in: same arithmetic on the same floats
BOUNCER = '''
import math


class Bouncer:
    needs = ("lidar", "odom")

    def __init__(self, config, rng):
        pass

    def step(self, obs):
        ahead = [math.hypot(x, y) for x, y, _ in obs.raw_points.tolist()
                 if x > 0 and abs(y) < 0.3]
        nearest = min(ahead, default=math.inf)
        return (0.0, 0.0, 1.0) if nearest < 0.7 else (0.5, 0.0, 0.0)
'''


def sync_trial(router: str, *args: str, timeout_s: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "services", "trial", "--sync", "--connect",
                           router, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout_s)


def start_example(router: str) -> subprocess.Popen:
    """The example controller, isolated from the project (``-I``: no cwd on the path)."""
    return subprocess.Popen([sys.executable, "-I", str(EXAMPLE), "--connect", router],
                            cwd="/", stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


def test_a_sync_trial_equals_the_same_logic_in_process(router, tmp_path: Path) -> None:
    controller = start_example(router)
    try:
        done = sync_trial(router, "--task", "coverage", "--world", "box1", "--seed", "2",
                          "--duration", "40")
    finally:
        controller.terminate()
        controller.wait(timeout=10)
    assert done.returncode == 0, done.stderr[-3000:]
    over_bus = json.loads(done.stdout)
    assert over_bus["trial_id"] == "coverage-box1-bus-s2"
    assert over_bus["sync"]["answers"] == 401 and over_bus["sync"]["stale"] == 0
    plugin = tmp_path / "bouncer.py"
    plugin.write_text(textwrap.dedent(BOUNCER))
    local = run_trial(TrialSpec(world="box1", seed=2, duration_s=40.0,
                                controller=f"{plugin}:Bouncer"))
    # the states an in-process controller reported; one over the bus keeps its own
    skip = ("trial_id", "controller", "controller_config", "timeline", "controller_states_s",
            "lost_s")
    assert over_bus["distance_m"] > 2.0
    assert ({k: v for k, v in deterministic_part(over_bus).items() if k not in skip}
            == {k: v for k, v in deterministic_part(local).items() if k not in skip})


def test_a_controller_that_goes_silent_fails_the_trial_after_the_timeout(router) -> None:
    controller = start_example(router)
    trial = subprocess.Popen([sys.executable, "-m", "services", "trial", "--sync", "--connect",
                              router, "--world", "box1", "--duration", "600",
                              "--sync-timeout-s", "1"], cwd=ROOT, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    time.sleep(6.0)  # well into the trial
    controller.kill()
    controller.wait()
    out, err = trial.communicate(timeout=60)
    assert trial.returncode == 1, err[-2000:]
    result = json.loads(out)
    assert result["failed"] is True
    assert "the sync controller stopped answering" in result["error"]
    assert 0 < result["failed_at_s"] < 600


def test_no_controller_on_the_bus_is_a_clear_error(router) -> None:
    done = sync_trial(router, "--world", "box1", "--sync-startup-s", "1", timeout_s=60)
    assert done.returncode == 1
    assert "no sync controller on the bus" in done.stderr
    assert "zencomp/alive/r0/controller" in done.stderr


def test_a_sync_campaign_runs_every_trial_over_the_bus(router, tmp_path: Path) -> None:
    controller = start_example(router)
    try:
        done = subprocess.run([sys.executable, "-m", "services", "campaign", "--sync",
                               "--connect", router, "--worlds", "box1,simple", "--trials", "2",
                               "--duration", "10", "--out", str(tmp_path)], cwd=ROOT,
                              capture_output=True, text=True, timeout=300)
    finally:
        controller.terminate()
        controller.wait(timeout=10)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [json.loads(x) for x in (tmp_path / "trials.jsonl").read_text().splitlines()]
    assert sorted(r["trial_id"] for r in lines) == [
        "coverage-box1-bus-000", "coverage-box1-bus-001", "coverage-simple-bus-000",
        "coverage-simple-bus-001"]
    assert all(not r.get("failed") and r["sync"]["answers"] == 101 for r in lines)
    assert "| box1 | 1 | bus | 2 | 0 |" in (tmp_path / "scoreboard.md").read_text()
