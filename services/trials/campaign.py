"""Campaigns: many randomized lock-step trials on any executor, exactly once, resumable.

Each trial's seed derives from the campaign seed, its world and its index, so the
results do not depend on where, how many at a time or in which order the trials ran.
Trials are fed to a :mod:`~services.trials.executors` executor (this process, a local
spawn pool or a Dask cluster) a few at a time, with the plug-in files they need; each
returns its result and its map. Only this process writes: the map first, then the result
as one flushed, synced line of ``trials.jsonl`` (the commit), as each trial ends. A trial
that raises, or whose worker is lost, becomes a failed line, never the campaign's end; a
rerun skips what is there, so a killed campaign resumes without losing or duplicating any
trial. One campaign at a time writes a folder.
"""

from __future__ import annotations

import fcntl
import logging
import os
import sys
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Executor, Future, wait
from contextlib import contextmanager
from pathlib import Path
from typing import TextIO

from services.trials.executors import executor as make_executor
from services.trials.progress import Progress
from services.trials.scoreboard import write_summaries
from services.trials.spec import CampaignSpec, TrialSpec, spec_fields
from shared.config import ConfigError
from shared.provenance import made_with
from shared.results import JsonLines, write_bytes_atomic

log = logging.getLogger("zencomp.campaign")
LOCK_NAME = ".campaign.lock"
LOST_LIMIT = 2  # a trial running this many times a pool lost a worker fails
Outcome = tuple[dict, dict[str, bytes]]  # a trial's result and its files (maps/ID.png)
Job = tuple[TrialSpec, dict[str, bytes]]  # a trial and the plug-in files it needs


def run_job(job: Job) -> Outcome:
    """One trial, wherever it runs: the plug-in files are put in place first. Whatever
    the trial raises costs that trial only: it comes back as a failed result."""
    from services.core.plugins import receive_files
    from services.trials.lockstep import run_trial  # physics and sensors: in workers only

    spec, files = job
    try:
        receive_files(files)
        made: dict[str, bytes] = {}
        return run_trial(spec, artefacts=made), made
    except Exception as exc:  # a trial's own bug or fault must not end the campaign
        return failed(spec, f"{type(exc).__name__}: {exc}", traceback.format_exc()), {}


def failed(spec: TrialSpec, error: str, details: str = "") -> dict:
    """A trial that produced no result, as a journal line that says why."""
    return {"trial_id": spec.trial_id, **spec_fields(spec), "made_with": made_with(),
            "failed": True, "error": error,
            **({"traceback": details} if details else {})}


def plugin_files(spec: CampaignSpec) -> dict[str, bytes]:
    """The plug-in files and settings the campaign's trials name, by path, to ship along."""
    paths = [c.rpartition(":")[0] for c, _ in spec.controllers if ".py:" in c]
    paths += [spec.controller_config] if spec.controller_config else []
    return {p: Path(p).read_bytes() for p in dict.fromkeys(paths)}


class Feed:
    """Jobs fed to an executor ``window`` at a time, their outcomes as each finishes.

    Only a few trials are ever submitted and unfinished, so each is journalled as it
    ends (with a window of one, before the next starts), and ``pending`` names the
    trials a lost worker may have taken with it.
    """

    def __init__(self, jobs: list[Job], pool: Executor, window: int) -> None:
        self.todo, self.pool, self.window = iter(jobs), pool, max(1, window)
        self.pending: dict[Future, Job] = {}

    def _top_up(self) -> None:
        while len(self.pending) < self.window and (job := next(self.todo, None)):
            self.pending[self.pool.submit(run_job, job)] = job

    def outcomes(self) -> Iterator[Outcome]:
        self._top_up()
        try:
            while self.pending:
                done, _ = wait(self.pending, return_when=FIRST_COMPLETED)
                for future in done:
                    yield self._outcome(future)
                self._top_up()
        finally:
            for future in self.pending:
                future.cancel()

    def finished(self) -> Iterator[Outcome]:
        """The outcomes of submitted trials that ended but were not yet taken (after
        Ctrl-C, once the pool has let its running trials end)."""
        for future in [f for f in self.pending if f.done() and not f.cancelled()]:
            try:
                yield self._outcome(future)
            except BrokenExecutor:
                continue

    def _outcome(self, future: Future) -> Outcome:
        """A finished trial's outcome; a worker lost under it raises ``BrokenExecutor``
        (the pool is gone), any other executor failure fails that trial only."""
        job = self.pending[future]
        try:
            outcome = future.result()
        except BrokenExecutor:
            raise
        except Exception as exc:  # e.g. Dask giving up on a trial whose workers all died
            outcome = failed(job[0], f"its worker failed: {type(exc).__name__}: {exc}"), {}
        del self.pending[future]
        return outcome


@contextmanager
def locked(out: Path) -> Iterator[None]:
    """Hold ``out/.campaign.lock`` while the campaign writes: a second campaign on the
    same folder is refused, naming the first one's process."""
    out.mkdir(parents=True, exist_ok=True)
    with (out / LOCK_NAME).open("a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "unknown"
            raise ConfigError(f"{out} is being written by another campaign (process "
                              f"{holder}); wait for it to end, or give this one another "
                              "--out") from None
        fh.seek(0)
        fh.truncate()
        fh.write(str(os.getpid()))
        fh.flush()
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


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


def run_on_executor(journal: JsonLines, jobs: list[Job], seen: set[str], progress: Progress,
                    out: Path, workers: int, cluster: str,
                    on_result: Callable[[dict], None] | None) -> None:
    """Every job on the campaign's executor, each outcome journalled as it ends. A pool
    that loses a worker is started again for the trials not yet journalled; a trial that
    was running each of ``LOST_LIMIT`` times a worker was lost fails, with that reason.
    Ctrl-C lets the running trials end and keeps them."""
    lost: Counter[str] = Counter()
    while jobs := [j for j in jobs if j[0].trial_id not in seen]:
        with make_executor(workers, cluster) as (pool, window):
            feed = Feed(jobs, pool, window)
            try:
                record_results(journal, feed.outcomes(), seen, progress, out, on_result)
                return
            except BrokenExecutor as exc:
                running = list(feed.pending.values())
                log.warning("a worker was lost (%s); %d trial(s) it may have held run again",
                            exc, len(running))
            except KeyboardInterrupt:
                for future in feed.pending:  # queued trials never start...
                    future.cancel()
                pool.shutdown(wait=True)     # ...running ones end, and are kept
                record_results(journal, feed.finished(), seen, progress, out, on_result)
                raise
        for spec, _ in running:
            lost[spec.trial_id] += 1
        record_results(journal, ((failed(spec, f"its worker was lost {LOST_LIMIT} times"), {})
                                 for spec, _ in running if lost[spec.trial_id] >= LOST_LIMIT),
                       seen, progress, out, on_result)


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
    with locked(out), JsonLines(out / "trials.jsonl") as journal:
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
            run_on_executor(journal, [(t, plugin_files(spec)) for t in todo], seen,
                            progress, out, workers, cluster, on_result)
        by_id = {r["trial_id"]: r for r in journal.records() if r["trial_id"] in wanted}
    results = [by_id[s.trial_id] for s in specs]
    write_summaries(results, spec, out)
    return results
