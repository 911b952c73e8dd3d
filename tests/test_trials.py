"""Lock-step trials and campaigns: determinism, worker independence, resume after a kill."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.trials.campaign import CampaignSpec, run_campaign
from services.trials.lockstep import deterministic_part, run_trial
from services.trials.spec import TrialSpec
from tests.conftest import ROOT

SHORT_S = 20.0


def test_same_seed_same_result_bit_for_bit() -> None:
    spec = TrialSpec(world="box2", seed=7, preset="final", duration_s=SHORT_S)
    a, b = run_trial(spec), run_trial(spec)
    assert json.dumps(deterministic_part(a), sort_keys=True) == \
        json.dumps(deterministic_part(b), sort_keys=True)
    assert a["distance_m"] > 5.0  # the robot really drove
    other = run_trial(TrialSpec(world="box2", seed=8, preset="final", duration_s=SHORT_S))
    assert other["start"] != a["start"]
    assert deterministic_part(other)["timeline"] != deterministic_part(a)["timeline"]


def test_trial_result_fields_and_bounds(tmp_path: Path) -> None:
    result = run_trial(TrialSpec(world="box1", seed=3, duration_s=SHORT_S), tmp_path)
    for key in ("world", "seed", "preset", "tiles_pct", "swept_pct", "best_tiles_pct",
                "distance_m", "contacts", "sim_duration_s", "wall_s", "real_time_factor"):
        assert key in result
    assert result["sim_duration_s"] == pytest.approx(SHORT_S)
    assert 0 < result["tiles_pct"] <= result["best_tiles_pct"] <= 100
    assert 0 < result["swept_pct"] <= 100
    assert (tmp_path / "maps" / f"{result['trial_id']}.png").stat().st_size > 1000


def campaign(out: Path, workers: int) -> list[dict]:
    spec = CampaignSpec(worlds=("simple", "box1"), presets=("paper", "final"), trials=2,
                        seed=4, duration_s=10.0)
    return run_campaign(spec, out, workers=workers, stream=io.StringIO())


def test_campaign_results_do_not_depend_on_worker_count(tmp_path: Path) -> None:
    one = campaign(tmp_path / "one", workers=1)
    two = campaign(tmp_path / "two", workers=2)
    assert [deterministic_part(r) for r in one] == [deterministic_part(r) for r in two]
    assert len({r["trial_id"] for r in one}) == 8
    for name in ("summary.md", "summary.csv", "coverage_over_time.png"):
        assert (tmp_path / "two" / name).stat().st_size > 100
    table = (tmp_path / "two" / "summary.md").read_text()
    assert "| simple | paper | 2 |" in table and "| box1 | final | 2 |" in table
    # both presets face the same starts (and seeds); the starts differ between trials
    by_key = {(r["world"], r["preset"], r["index"]): r for r in one}
    for world in ("simple", "box1"):
        for index in range(2):
            paper, final = by_key[(world, "paper", index)], by_key[(world, "final", index)]
            assert (paper["start"], paper["seed"]) == (final["start"], final["seed"])
            assert paper["timeline"] != final["timeline"]  # and the presets do drive apart
        assert by_key[(world, "paper", 0)]["start"] != by_key[(world, "paper", 1)]["start"]


def test_a_killed_campaign_resumes_without_loss_or_duplicates(tmp_path: Path) -> None:
    out = tmp_path / "camp"
    cmd = [sys.executable, "-m", "services", "campaign", "--worlds", "simple,box1",
           "--presets", "paper", "--trials", "3", "--seed", "9", "--duration", "10",
           "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    journal = out / "trials.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if journal.exists() and journal.read_text().count("\n") >= 2:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    # its pool workers and the resource tracker notice and exit: nothing runs on
    assert live_in_group(proc.pid, wait_s=30.0) == []
    done_before = journal.read_text().count("\n")
    assert 2 <= done_before < 6
    before = journal.read_text().splitlines()[:done_before]
    with journal.open("a") as fh:  # a writer killed mid-line leaves a fragment
        fh.write('{"trial_id": "coverage-simple-pa')
    subprocess.run(cmd, cwd=ROOT, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, timeout=300)
    lines = journal.read_text().splitlines()
    ids = [json.loads(line)["trial_id"] for line in lines]
    assert len(ids) == len(set(ids)) == 6
    assert lines[:done_before] == before  # what was written before the kill is untouched
    reference = campaign_reference(tmp_path / "ref")
    resumed = {json.loads(line)["trial_id"]: deterministic_part(json.loads(line))
               for line in lines}
    assert resumed == reference


def campaign_reference(out: Path) -> dict[str, dict]:
    spec = CampaignSpec(worlds=("simple", "box1"), presets=("paper",), trials=3, seed=9,
                        duration_s=10.0)
    results = run_campaign(spec, out, workers=1, stream=io.StringIO())
    return {r["trial_id"]: deterministic_part(json.loads(json.dumps(r))) for r in results}


REFERENCE = ROOT / "tests" / "data" / "activity1-reference.jsonl"


@pytest.mark.parametrize("line", REFERENCE.read_text().splitlines(),
                         ids=lambda line: json.loads(line)["trial_id"])
def test_activity1_trials_match_the_stored_results_bit_for_bit(line: str) -> None:
    """Two full 180 s trials of the published Activity-1 campaign, stored as the first
    implementation ran them: the reference engine still gives them bit for bit."""
    stored = json.loads(line)
    spec = TrialSpec(**{k: stored[k] for k in ("world", "seed", "preset", "duration_s",
                                                "task", "index")}, engine="reference")
    fresh = json.loads(json.dumps(deterministic_part(run_trial(spec))))
    assert fresh.pop("engine") == "reference"
    assert fresh.pop("trial_id") == stored.pop("trial_id") + "-reference"
    # fields added to results since the line was stored are new, not different
    assert json.dumps({k: fresh.get(k) for k in stored}, sort_keys=True) \
        == json.dumps(stored, sort_keys=True)


def live_in_group(pgid: int, wait_s: float = 5.0) -> list[int]:
    """Processes of group ``pgid`` still running (not zombies) after up to ``wait_s``."""
    deadline = time.monotonic() + wait_s
    while True:
        live = []
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                live.append(int(stat.parent.name))
        if not live or time.monotonic() > deadline:
            return live
        time.sleep(0.1)


@pytest.mark.integration
def test_ctrl_c_during_a_campaign_says_what_was_kept_and_the_rerun_finishes(tmp_path) -> None:
    out = tmp_path / "c"
    cmd = [sys.executable, "-m", "services", "campaign", "--task", "coverage", "--worlds",
           "simple", "--presets", "final", "--trials", "16", "--duration", "30", "--seed", "3",
           "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    journal = out / "trials.jsonl"
    deadline = time.monotonic() + 120
    while not (journal.exists() and journal.read_text().count("\n") >= 2):
        assert time.monotonic() < deadline and proc.poll() is None
        time.sleep(0.05)
    at_interrupt = journal.read_text().count("\n")
    os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert live_in_group(proc.pid) == []  # no worker of the pool outlives the campaign
    kept = journal.read_text().count("\n")
    # both workers were running a trial: they end, and are kept
    assert at_interrupt < kept < 16
    assert "Traceback" not in stdout + stderr
    assert f"interrupted: {kept} of 16 trials are kept in {journal}; run the same command " \
        "again to resume" in stderr
    rerun = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0 and f"16 trials, {kept} already done" in rerun.stderr
    ids = [json.loads(line)["trial_id"] for line in journal.read_text().splitlines()]
    assert len(ids) == len(set(ids)) == 16
