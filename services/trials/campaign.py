"""Campaigns: many randomized lock-step trials across worker processes, resumable.

Each trial's seed derives from the campaign seed, its world and its index, so the
results do not depend on how many workers ran them or in which order. Finished
trials are appended to ``trials.jsonl`` as they end (one line each, flushed); a
rerun skips them, so a killed campaign resumes without losing or duplicating any.
"""

from __future__ import annotations

import logging
import multiprocessing
import signal
import sys
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import TextIO

from services.trials.progress import Progress
from services.trials.scoreboard import write_summaries
from services.trials.spec import CampaignSpec, TrialSpec
from shared.results import JsonLines

log = logging.getLogger("zencomp.campaign")


def _run_one(job: tuple[TrialSpec, str]) -> dict:
    from services.trials.lockstep import run_trial  # physics and sensors: in workers only

    spec, out = job
    return run_trial(spec, Path(out))


def _leave_ctrl_c_to_the_coordinator() -> None:
    """Workers ignore SIGINT: Ctrl-C reaches the whole process group, and the coordinator
    alone decides (it stops the pool and says what was kept)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_jobs(jobs: list[tuple[TrialSpec, str]], workers: int) -> Iterator[dict]:
    """Results as trials finish; several workers run in ``spawn``-started processes."""
    if workers <= 1:
        yield from map(_run_one, jobs)
        return
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(processes=workers, maxtasksperchild=20,
                  initializer=_leave_ctrl_c_to_the_coordinator) as pool:
        yield from pool.imap_unordered(_run_one, jobs)


def kept_trials(spec: CampaignSpec, out: Path) -> int:
    """How many of the campaign's trials ``out/trials.jsonl`` holds (what a rerun skips)."""
    wanted = {s.trial_id for s in spec.trial_specs()}
    with JsonLines(out / "trials.jsonl") as journal:
        return len({r["trial_id"] for r in journal.records()} & wanted)


def record_results(journal: JsonLines, results: Iterable[dict], seen: set[str],
                   progress: Progress) -> int:
    """Append each new result once; returns how many were written."""
    written = 0
    for result in results:
        if result["trial_id"] in seen:  # a late duplicate: keep the first
            continue
        journal.append(result)
        seen.add(result["trial_id"])
        written += 1
        progress.step()
    return written


def run_campaign(spec: CampaignSpec, out: Path, workers: int = 1,
                 stream: TextIO = sys.stderr,
                 run_one: Callable[[TrialSpec], dict] | None = None) -> list[dict]:
    """Run what is missing from ``out/trials.jsonl``, then rewrite the summaries.

    ``run_one`` replaces the lock-step run of a trial (sync trials): then trials run
    one at a time in this process.
    """
    specs = spec.trial_specs()
    wanted = {s.trial_id for s in specs}
    with JsonLines(out / "trials.jsonl") as journal:
        seen = {r["trial_id"] for r in journal.records()} & wanted
        jobs = [(s, str(out)) for s in specs if s.trial_id not in seen]
        log.info("%d trials, %d already done, %d to run on %d worker(s)", len(specs),
                 len(seen), len(jobs), workers)
        progress = Progress(len(specs), len(seen), stream)
        progress.draw()
        runs = (map(run_one, (s for s, _ in jobs)) if run_one is not None
                else run_jobs(jobs, workers))
        record_results(journal, runs, seen, progress)
        by_id = {r["trial_id"]: r for r in journal.records() if r["trial_id"] in wanted}
    results = [by_id[s.trial_id] for s in specs]
    write_summaries(results, spec, out)
    return results
