"""Campaigns: many randomized lock-step trials across worker processes, resumable.

Each trial's seed derives from the campaign seed, its world and its index, so the
results do not depend on how many workers ran them or in which order. Finished
trials are appended to ``trials.jsonl`` as they end (one line each, flushed); a
rerun skips them, so a killed campaign resumes without losing or duplicating any.
"""

from __future__ import annotations

import logging
import multiprocessing
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from services.trials.lockstep import TrialSpec, run_trial, trial_seed
from services.trials.summary import write_summary
from shared.results import JsonLines

log = logging.getLogger("zencomp.campaign")


@dataclass(frozen=True)
class CampaignSpec:
    """Which trials a campaign holds."""

    worlds: tuple[str, ...]
    presets: tuple[str, ...] = ("paper",)
    trials: int = 10
    seed: int = 1
    duration_s: float = 180.0
    task: str = "coverage"

    def __post_init__(self) -> None:
        if not self.worlds or not self.presets or self.trials < 1 or self.seed < 0:
            raise ValueError("a campaign needs worlds, presets, trials >= 1 and seed >= 0")

    def trial_specs(self) -> list[TrialSpec]:
        """Every trial, in a fixed order: world, then preset, then index."""
        return [TrialSpec(world=w, seed=trial_seed(self.seed, w, i), preset=p,
                          duration_s=self.duration_s, task=self.task, index=i)
                for w in self.worlds for p in self.presets for i in range(self.trials)]


def _run_one(job: tuple[TrialSpec, str]) -> dict:
    spec, out = job
    return run_trial(spec, Path(out))


def run_jobs(jobs: list[tuple[TrialSpec, str]], workers: int) -> Iterator[dict]:
    """Results as trials finish; several workers run in ``spawn``-started processes."""
    if workers <= 1:
        yield from map(_run_one, jobs)
        return
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(processes=workers, maxtasksperchild=20) as pool:
        yield from pool.imap_unordered(_run_one, jobs)


class Progress:
    """A one-line progress bar on a terminal stream."""

    def __init__(self, total: int, done: int, stream: TextIO = sys.stderr,
                 label: Callable[[], str] = lambda: "") -> None:
        self.total, self.done, self.stream, self.label = total, done, stream, label
        self.started = time.monotonic()
        self.new = 0

    def step(self) -> None:
        self.done += 1
        self.new += 1
        self.draw()

    def draw(self) -> None:
        if not self.stream.isatty() and 0 < self.done < self.total and self.new == 0:
            return
        width = 30
        filled = int(width * self.done / max(1, self.total))
        rate = self.new / max(1e-9, time.monotonic() - self.started)
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        start, end = ("\r", "") if self.stream.isatty() else ("", "\n")
        self.stream.write(f"{start}[{'#' * filled}{'.' * (width - filled)}] {self.done}/"
                          f"{self.total} trials, eta {eta:5.0f} s {self.label()}{end}")
        if self.done >= self.total and self.stream.isatty():
            self.stream.write("\n")
        self.stream.flush()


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
                 stream: TextIO = sys.stderr) -> list[dict]:
    """Run what is missing from ``out/trials.jsonl``, then rewrite the summaries."""
    specs = spec.trial_specs()
    wanted = {s.trial_id for s in specs}
    with JsonLines(out / "trials.jsonl") as journal:
        seen = {r["trial_id"] for r in journal.records()} & wanted
        jobs = [(s, str(out)) for s in specs if s.trial_id not in seen]
        log.info("%d trials, %d already done, %d to run on %d worker(s)", len(specs),
                 len(seen), len(jobs), workers)
        progress = Progress(len(specs), len(seen), stream)
        progress.draw()
        record_results(journal, run_jobs(jobs, workers), seen, progress)
        by_id = {r["trial_id"]: r for r in journal.records() if r["trial_id"] in wanted}
    results = [by_id[s.trial_id] for s in specs]
    write_summary(results, out)
    return results
