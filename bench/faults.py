"""Faults injected into live trials, and every result written checked: true, or marked.

Each injection starts a fresh ``zencomp up`` (box1, the final sweep, a ``--duration`` s
trial, the supervisor restarting what crashes). At a random moment of the trial it kills
(SIGKILL), pauses (SIGSTOP for 1, 5 or 10 s, then SIGCONT) or restarts (SIGTERM) one
service: the router, sim, LiDAR, controller, evaluator or viewer. It then waits for the run
to end and reads every result it wrote. A result is

* ``marked``: it says what happened to it (``valid: false`` with a reason, ``resumed``,
  or ``complete: false``, the trial cut by a stop);
* ``true``: unmarked, and its ``swept_pct`` lies within the tolerance of the unharmed
  runs' (their range widened by ``--tolerance-pct`` on each side);
* ``silently_wrong``: unmarked and outside it, listed with the fault.

A run that writes no result is ``lost``; one that does not end within the trial's time
plus 90 s is ``hung``. One seed draws every choice.

Campaigns (``--campaigns``): a campaign of 6 trials on a pool of 2 workers, with a worker
SIGKILLed, or the submitting process SIGKILLed and the same command run again (it
resumes), at a random moment up to 2 s after its first trial ended. Each ``trials.jsonl``
must hold every trial exactly once, and no process of the campaign may outlive it.

    python bench/faults.py --injections 50 --out docs/bench/faults.json
    python bench/faults.py --injections 0 --campaigns 20 --out docs/bench/faults-campaigns.json
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench.report import emit  # noqa: E402
from tests.conftest import Up  # noqa: E402

SERVICES = ("router", "sim", "lidar", "controller", "coverage", "viewer")
FAULTS = ("kill", "pause1", "pause5", "pause10", "restart")
UP = ("--world", "box1", "--preset", "final", "--task", "coverage")


def results_of(folder: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted(folder.rglob("coverage.json"))
            if "latest" not in p.parts]


def marked(result: dict) -> bool:
    return result.get("valid") is False or "resumed" in result or not result.get("complete")


def run(folder: Path, duration_s: float, fault: tuple[str, str, float] | None) -> dict:
    """One trial under ``zencomp up``; ``fault`` = (service, fault, wall seconds in)."""
    up = Up(*UP, "--duration", str(duration_s), "--results", str(folder))
    started, hung = time.monotonic(), False
    try:
        up.pid("coverage")
        if fault is not None:
            service, kind, at_s = fault
            pid = up.pid(service)
            time.sleep(at_s)
            try:
                if kind == "kill":
                    os.kill(pid, signal.SIGKILL)
                elif kind == "restart":
                    os.kill(pid, signal.SIGTERM)
                else:
                    os.kill(pid, signal.SIGSTOP)
                    time.sleep(float(kind.removeprefix("pause")))
                    os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass  # it had ended already: the injection is a no-op, said in the row
        try:
            up.wait(duration_s + 90)
        except subprocess.TimeoutExpired:
            hung = True
    finally:
        up.close()
    return {"results": results_of(folder), "hung": hung,
            "wall_s": round(time.monotonic() - started, 1)}


CAMPAIGN = ("--task", "coverage", "--worlds", "simple,box1", "--presets", "final",
            "--trials", "3", "--duration", "180", "--workers", "2")


def children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the live children of ``pid``."""
    found = []
    for entry in Path("/proc").iterdir():
        try:
            stat = (entry / "stat").read_text()
            if entry.name.isdigit() and int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append((int(entry.name), (entry / "cmdline").read_bytes().decode()))
        except (OSError, ValueError, IndexError):
            continue
    return found


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def campaign(folder: Path, kind: str, at_s: float) -> dict:
    """A campaign with a worker or the submitter killed ``at_s`` after its first trial
    ended; is every trial journalled once, and is no process of it left?"""
    command = [sys.executable, "-m", "services", "campaign", *CAMPAIGN, "--out", str(folder)]
    proc = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    journal = folder / "trials.jsonl"  # the kill lands ``at_s`` after the first trial ended
    while proc.poll() is None and not (journal.exists() and journal.stat().st_size):
        time.sleep(0.05)
    time.sleep(at_s)
    family = [p for p, _ in children(proc.pid)]
    workers = [p for p, cmd in children(proc.pid) if "resource_tracker" not in cmd]
    killed = proc.poll() is None and (kind == "submitter" or bool(workers))
    if kind == "worker" and workers:
        os.kill(workers[0], signal.SIGKILL)
    elif kind == "submitter":
        proc.kill()
    proc.wait(timeout=300)
    ended_s = time.monotonic()
    while (left := [p for p in family if alive(p)]) and time.monotonic() < ended_s + 10:
        time.sleep(0.1)  # the workers' parent watch polls every 0.5 s, then they shut down
    family_exit_s = round(time.monotonic() - ended_s, 2)
    if kind == "submitter":
        subprocess.run(command, cwd=ROOT, capture_output=True, timeout=300, check=False)
    lines = [json.loads(line) for line in (folder / "trials.jsonl").read_text().splitlines()]
    ids = [row["trial_id"] for row in lines]
    return {"kind": kind, "at_s": at_s, "killed": killed, "trials": len(ids),
            "distinct": len(set(ids)),
            "failed": sum(1 for row in lines if row.get("failed")), "left_running": len(left),
            "family_exit_s": family_exit_s}


def campaigns(count: int, rng: random.Random, work: Path) -> dict:
    rows = [campaign(work / f"campaign{k}", ("worker", "submitter")[k % 2],
                     round(rng.uniform(0.0, 2.0), 2)) for k in range(count)]
    expected = 2 * 3
    return {"runs": rows, "killed_mid_run": sum(1 for r in rows if r["killed"]),
            "every_trial_once": sum(
        1 for r in rows if r["trials"] == r["distinct"] == expected),
        "processes_left_after_10_s": sum(r["left_running"] for r in rows),
        "family_exit_s_max": max((r["family_exit_s"] for r in rows), default=0.0)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--injections", type=int, default=50)
    parser.add_argument("--baselines", type=int, default=3)
    parser.add_argument("--duration", type=float, default=20.0, help="trial, sim seconds")
    parser.add_argument("--tolerance-pct", type=float, default=0.5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--work", default="/tmp/zencomp-faults")
    parser.add_argument("--campaigns", type=int, default=0)
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    rng = random.Random(args.seed)
    work = Path(args.work)
    killed = campaigns(args.campaigns, rng, work) if args.campaigns else None
    baseline = []
    for k in range(args.baselines if args.injections else 0):
        outcome = run(work / f"base{k}", args.duration, None)
        baseline += [r["swept_pct"] for r in outcome["results"] if not marked(r)]
    low = min(baseline, default=0.0) - args.tolerance_pct
    high = max(baseline, default=0.0) + args.tolerance_pct
    plan = [(SERVICES[k % len(SERVICES)], FAULTS[(k // len(SERVICES)) % len(FAULTS)])
            for k in range(args.injections)]
    rows, counts = [], {"true": 0, "marked": 0, "silently_wrong": 0, "lost": 0, "hung": 0}
    for k, (service, kind) in enumerate(plan):
        at_s = round(rng.uniform(2.0, args.duration - 4.0), 2)
        outcome = run(work / f"inject{k}", args.duration, (service, kind, at_s))
        verdicts = []
        for result in outcome["results"]:
            if marked(result):
                verdicts.append("marked")
            elif low <= result["swept_pct"] <= high:
                verdicts.append("true")
            else:
                verdicts.append("silently_wrong")
        if not outcome["results"]:
            verdicts.append("lost")
        if outcome["hung"]:
            verdicts.append("hung")
        for verdict in verdicts:
            counts[verdict] += 1
        rows.append({"service": service, "fault": kind, "at_s": at_s, "verdicts": verdicts,
                     "wall_s": outcome["wall_s"],
                     "results": [{k_: r.get(k_) for k_ in (
                         "complete", "valid", "invalid_reason", "resumed", "gaps", "undriven",
                         "swept_pct", "sim_duration_s", "invalid_before")}
                         for r in outcome["results"]]})
        print(f"{k + 1}/{len(plan)} {service} {kind} at {at_s} s: {verdicts}", file=sys.stderr)
    emit("faults", {"duration_s": args.duration, "seed": args.seed,
                    "baseline_swept_pct": baseline, "tolerance": [round(low, 3), round(high, 3)],
                    "counts": counts, "injections": rows, "campaigns": killed}, args.out)


if __name__ == "__main__":
    main()
