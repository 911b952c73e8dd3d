"""Campaigns keep every finished trial, whatever goes wrong: a trial that raises, a worker
killed under a trial, an in-process campaign killed half-way, a second campaign on the
same folder. Real spawned pools and real short lock-step trials."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.trials.campaign import CampaignSpec, locked, run_campaign
from tests.conftest import ROOT

KILLER = '''
import os
from pathlib import Path

from shared.roles.plugin import Command


class KillsItsWorker:
    """Kills the process it runs in on its first step, while {marker} is missing (it
    makes the file first); with {marker} there, it stands still."""

    needs = ("odom",)

    def __init__(self, config, rng):
        pass

    def step(self, obs):
        marker = Path({marker!r})
        if {always} or not marker.exists():
            marker.touch()
            os.kill(os.getpid(), 9)
        return Command()
'''


def _killer(folder: Path, always: bool) -> str:
    path = folder / f"killer_{int(always)}.py"
    path.write_text(KILLER.format(marker=str(folder / "killed_once"), always=always))
    return f"{path}:KillsItsWorker"


def _ids(out: Path) -> list[str]:
    return [json.loads(line)["trial_id"] for line in (out / "trials.jsonl").read_text()
            .splitlines()]


@pytest.mark.parametrize("workers", [1, 2])
def test_a_trial_that_raises_fails_alone_and_the_campaign_goes_on(tmp_path, workers) -> None:
    gone = tmp_path / "gone.toml"
    gone.write_text((ROOT / "worlds" / "simple.toml").read_text())
    spec = CampaignSpec(worlds=("simple", str(gone)), presets=("final",), trials=2,
                        seed=1, duration_s=3.0, task="coverage")
    gone.unlink()  # the world file vanishes between the checks and the trials
    results = run_campaign(spec, tmp_path / "out", workers=workers)
    assert len(results) == len(set(_ids(tmp_path / "out"))) == 4
    broken = [r for r in results if r.get("failed")]
    assert len(broken) == 2 and all("WorldError" in r["error"] for r in broken)
    assert all(r["world"] == str(gone) for r in broken)
    assert all(not r.get("failed") and r["distance_m"] > 0.0 for r in results
               if r["world"] == "simple")


def test_a_worker_killed_under_a_trial_has_the_trial_run_again(tmp_path) -> None:
    spec = CampaignSpec(worlds=("simple",), presets=("final",), trials=3, seed=2,
                        duration_s=2.0, task="coverage",
                        controllers=((_killer(tmp_path, always=False), ""),))
    results = run_campaign(spec, tmp_path / "out", workers=2)
    assert (tmp_path / "killed_once").exists()  # a worker really died
    assert len(_ids(tmp_path / "out")) == len(set(_ids(tmp_path / "out"))) == 3
    assert not any(r.get("failed") for r in results)


def test_a_trial_that_always_kills_its_worker_fails_with_the_reason(tmp_path) -> None:
    spec = CampaignSpec(worlds=("simple",), presets=("final",), trials=1, seed=2,
                        duration_s=2.0, task="coverage",
                        controllers=((_killer(tmp_path, always=True), ""),))
    [result] = run_campaign(spec, tmp_path / "out", workers=2)
    assert result["failed"] and result["error"] == "its worker was lost 2 times"
    assert _ids(tmp_path / "out") == [result["trial_id"]]


def test_an_in_process_campaign_journals_each_trial_as_it_ends(tmp_path) -> None:
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "services", "campaign", "--task", "coverage", "--worlds",
           "simple", "--presets", "final", "--trials", "8", "--duration", "20", "--seed",
           "4", "--workers", "1", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    journal, deadline = out / "trials.jsonl", time.monotonic() + 120
    while not (journal.exists() and journal.read_text().count("\n") >= 2):
        assert proc.poll() is None, "the campaign wrote nothing before it ended"
        assert time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = journal.read_text().count("\n")
    assert 2 <= kept < 8


def test_a_second_campaign_on_a_folder_in_use_is_refused(tmp_path) -> None:
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "services", "campaign", "--task", "coverage", "--worlds",
           "simple", "--trials", "1", "--duration", "2", "--out", str(out)]
    with locked(out):
        second = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert second.returncode == 2
    assert "is being written by another campaign" in second.stderr
    assert "Traceback" not in second.stderr
    assert not (out / "trials.jsonl").exists()
    again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and len(_ids(out)) == 1  # the lock went with its holder
