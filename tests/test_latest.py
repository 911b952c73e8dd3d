"""Two stacks writing into one results folder: each has its own ``latest-<stack>``, and
``latest`` never moves under a trial of another stack that is still running."""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from services.evaluator.latest import STALE_S, LatestClaim
from services.evaluator.live import save
from shared.results import stack_key
from tests.conftest import free_port, live_results


def write(out: Path, claim: LatestClaim, run: str) -> Path:
    args = argparse.Namespace(out=str(out), name="coverage", duration=180.0)
    save(args, run, {"swept_pct": 1.0, "complete": True}, {}, claim)
    [folder] = [f for f, _ in live_results(out) if f.name.endswith(f"-{run}")]
    return folder


def target(out: Path, link: str) -> str | None:
    path = out / link
    return os.readlink(path) if path.is_symlink() else None


def test_a_stack_names_its_robot_and_router() -> None:
    assert stack_key("r0", "tcp/127.0.0.1:7447") == "r0-7447"
    assert stack_key("r1", "tcp/router:7448") == "r1-router-7448"


def test_latest_stays_with_the_running_trial_of_the_stack_that_claimed_it(tmp_path) -> None:
    first, second = LatestClaim(tmp_path, "r0-7447"), LatestClaim(tmp_path, "r0-7448")
    first.begin()  # the first stack's trial runs
    second.begin()
    assert first.held and not second.held and second.holder() == "r0-7447"
    b = write(tmp_path, second, "b")  # the second stack's trial ends first
    assert target(tmp_path, "latest") is None and target(tmp_path, "latest-r0-7448") == b.name
    a = write(tmp_path, first, "a")
    assert target(tmp_path, "latest") == a.name == target(tmp_path, "latest-r0-7447")
    second.begin()  # its next trial: nobody holds latest now
    c = write(tmp_path, second, "c")
    assert target(tmp_path, "latest") == c.name == target(tmp_path, "latest-r0-7448")
    assert target(tmp_path, "latest-r0-7447") == a.name


def test_a_claim_whose_evaluator_is_gone_holds_nothing(tmp_path) -> None:
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    claim = LatestClaim(tmp_path, "r0-7448")
    claim.path.parent.mkdir(parents=True)
    claim.path.write_text(f"r0-7447 {gone.pid} {claim.me.split()[2]}\n")  # killed, this host
    assert claim.holder() is None
    claim.path.write_text(f"r0-7447 {os.getpid()} elsewhere\n")  # alive, another host
    assert claim.holder() == "r0-7447"
    old = time.time() - STALE_S - 1
    os.utime(claim.path, (old, old))  # but no heartbeat for STALE_S
    assert claim.holder() is None
    assert write(tmp_path, claim, "b").name == target(tmp_path, "latest")


@pytest.mark.integration
def test_two_live_stacks_share_a_results_folder(services, tmp_path) -> None:
    ends = [f"tcp/127.0.0.1:{free_port()}" for _ in range(2)]
    for end in ends:
        services("router", "--listen", end)
    first, second = (("--connect", end, "--world", "box1") for end in ends)
    out = ("--out", str(tmp_path))
    services("sim", *first)
    long = services("evaluator", "--task", "coverage", *first, "--duration", "600", *out)
    owner = tmp_path / ".inflight" / "latest.owner"
    deadline = time.monotonic() + 60
    while not owner.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert owner.read_text().startswith(stack_key("r0", ends[0]))  # its trial runs
    services("sim", *second)
    short = services("evaluator", "--task", "coverage", *second, "--duration", "3", *out)
    short.proc.wait(timeout=90)  # its 3 s trial ended and it exited
    [(b, result)] = live_results(tmp_path)  # the first stack's trial was left alone
    assert result["complete"] is True
    assert target(tmp_path, f"latest-{stack_key('r0', ends[1])}") == b.name
    assert target(tmp_path, "latest") is None  # held by the first stack's running trial
    long.proc.send_signal(signal.SIGINT)
    long.proc.wait(timeout=30)
    (a, partial), = [(f, r) for f, r in live_results(tmp_path) if f != b]
    assert partial["complete"] is False
    assert target(tmp_path, "latest") == a.name
    assert target(tmp_path, f"latest-{stack_key('r0', ends[0])}") == a.name
