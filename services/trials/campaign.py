"""Campaigns: many randomized lock-step trials on any executor, exactly once, resumable.

Each trial's seed derives from the campaign seed, its world and its index, so the
results do not depend on where, how many at a time or in which order the trials ran.
Trials go to a :mod:`~services.trials.executors` executor (this process, a local
spawn pool or a Dask cluster) with the plug-in files they need; each returns its
result and its map. Only this process writes: the map first, then the result as one
flushed, synced line of ``trials.jsonl`` (the commit). A rerun skips what is there, so
a killed campaign resumes without losing or duplicating any trial.
"""

from __future__ import annotations

import logging
import sys
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, as_completed
from pathlib import Path
from typing import TextIO

from services.trials.executors import executor as make_executor
from services.trials.progress import Progress
from services.trials.scoreboard import write_summaries
from services.trials.spec import CampaignSpec, TrialSpec
from shared.results import JsonLines, write_bytes_atomic

log = logging.getLogger("zencomp.campaign")
Outcome = tuple[dict, dict[str, bytes]]  # a trial's result and its files (maps/ID.png)
Job = tuple[TrialSpec, dict[str, bytes]]  # a trial and the plug-in files it needs


def run_job(job: Job) -> Outcome:
    """One trial, wherever it runs: the plug-in files are put in place first."""
    from services.plugins import receive_files
    from services.trials.lockstep import run_trial  # physics and sensors: in workers only

    spec, files = job
    receive_files(files)
    made: dict[str, bytes] = {}
    return run_trial(spec, artefacts=made), made


def plugin_files(spec: CampaignSpec) -> dict[str, bytes]:
    """The plug-in files and settings the campaign's trials name, by path, to ship along."""
    paths = [c.rpartition(":")[0] for c, _ in spec.controllers if ".py:" in c]
    paths += [spec.controller_config] if spec.controller_config else []
    return {p: Path(p).read_bytes() for p in dict.fromkeys(paths)}


def run_jobs(jobs: list[Job], pool: Executor) -> Iterator[Outcome]:
    """Outcomes as trials finish."""
    futures = [pool.submit(run_job, job) for job in jobs]
    try:
        for future in as_completed(futures):
            yield future.result()
    finally:
        for future in futures:
            future.cancel()


def kept_trials(spec: CampaignSpec, out: Path) -> int:
    """How many of the campaign's trials ``out/trials.jsonl`` holds (what a rerun skips)."""
    wanted = {s.trial_id for s in spec.trial_specs()}
    with JsonLines(out / "trials.jsonl") as journal:
        return len({r["trial_id"] for r in journal.records()} & wanted)


def record_results(journal: JsonLines, outcomes: Iterable[Outcome], seen: set[str],
                   progress: Progress, out: Path,
                   on_result: Callable[[dict], None] | None = None) -> int:
    """Write each new outcome once (its files, then its journal line); returns how many."""
    written = 0
    for result, files in outcomes:
        if result["trial_id"] in seen:  # a late duplicate: keep the first
            continue
        for name, data in files.items():
            write_bytes_atomic(out / name, data)
        journal.append(result)
        seen.add(result["trial_id"])
        written += 1
        progress.step()
        if on_result is not None:
            on_result(result)
    return written


def run_campaign(spec: CampaignSpec, out: Path, workers: int = 1,
                 stream: TextIO = sys.stderr,
                 run_one: Callable[[TrialSpec], dict] | None = None, cluster: str = "",
                 on_result: Callable[[dict], None] | None = None) -> list[dict]:
    """Run what is missing from ``out/trials.jsonl``, then rewrite the summaries.

    Trials run on ``workers`` local processes, or on the Dask scheduler at ``cluster``.
    ``run_one`` replaces the lock-step run of a trial (sync trials): then trials run
    one at a time in this process. ``on_result`` sees each newly recorded result.
    """
    specs = spec.trial_specs()
    wanted = {s.trial_id for s in specs}
    with JsonLines(out / "trials.jsonl") as journal:
        seen = {r["trial_id"] for r in journal.records()} & wanted
        todo = [s for s in specs if s.trial_id not in seen]
        log.info("%d trials, %d already done, %d to run %s", len(specs), len(seen),
                 len(todo), f"on {cluster}" if cluster else f"on {workers} worker(s)")
        progress = Progress(len(specs), len(seen), stream)
        progress.draw()
        if run_one is not None:
            record_results(journal, ((run_one(s), {}) for s in todo), seen, progress, out,
                           on_result)
        elif todo:
            files = plugin_files(spec)
            with make_executor(workers, cluster) as pool:
                record_results(journal, run_jobs([(s, files) for s in todo], pool), seen,
                               progress, out, on_result)
        by_id = {r["trial_id"]: r for r in journal.records() if r["trial_id"] in wanted}
    results = [by_id[s.trial_id] for s in specs]
    write_summaries(results, spec, out)
    return results
