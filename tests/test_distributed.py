"""Distributed campaigns over real Zenoh: runners die, the coordinator restarts, nothing is lost."""

from __future__ import annotations

import io
import json
import signal
import time
from pathlib import Path

import pytest

from services.trials.campaign import CampaignSpec, run_campaign
from services.trials.lockstep import deterministic_part

pytestmark = pytest.mark.integration
ARGS = ("--worlds", "simple,box1", "--presets", "paper", "--trials", "3", "--seed", "5",
        "--duration", "60")


def wait_for(predicate, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def lines(path: Path) -> list[dict]:
    return [json.loads(x) for x in path.read_text().splitlines()] if path.exists() else []


def test_runner_and_coordinator_crashes_lose_and_duplicate_nothing(services, router: str,
                                                                   tmp_path: Path) -> None:
    out = tmp_path / "dist"
    journal = out / "trials.jsonl"
    coordinator_args = ("campaign", "--distributed", "--name", "crash", *ARGS, "--out",
                        str(out), "--lease-s", "30", "--connect", router)
    coordinator = services("__main__", *coordinator_args)
    runners = [services("__main__", "runner", "--name", "crash", "--id", f"r{i}",
                        "--connect", router) for i in range(3)]
    # kill one runner in the middle of its first trial
    wait_for(lambda: "running coverage" in runners[0].output(), 60, "runner 0 to start a trial")
    runners[0].proc.send_signal(signal.SIGKILL)
    runners[0].proc.wait()
    # kill the coordinator once two results are in, then start it again
    wait_for(lambda: len(lines(journal)) >= 2, 120, "two recorded trials")
    coordinator.proc.send_signal(signal.SIGKILL)
    coordinator.proc.wait()
    restarted = services("__main__", *coordinator_args)
    wait_for(lambda: restarted.proc.poll() is not None, 240, "the campaign to finish")
    assert restarted.proc.returncode == 0, restarted.output()
    recorded = lines(journal)
    ids = [r["trial_id"] for r in recorded]
    assert len(ids) == len(set(ids)) == 6
    assert "runner r0 left" in restarted.output() or "runner r0 left" in coordinator.output()
    for runner in runners[1:]:
        wait_for(lambda r=runner: r.proc.poll() is not None, 30, "runners to exit when done")
        assert runner.proc.returncode == 0
    local = run_campaign(CampaignSpec(worlds=("simple", "box1"), trials=3, seed=5,
                                      duration_s=60.0), tmp_path / "local", workers=1,
                         stream=io.StringIO())
    expected = {r["trial_id"]: deterministic_part(json.loads(json.dumps(r))) for r in local}
    assert {r["trial_id"]: deterministic_part(r) for r in recorded} == expected
    assert len(list((out / "maps").glob("*.png"))) == 6
    assert (out / "summary.md").exists()
