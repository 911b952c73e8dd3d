"""The distributed campaign coordinator: hands out trial leases over Zenoh, records results.

Serves two queryables, ``zencomp/campaign/<name>/lease`` and ``.../report`` (see
``docs/campaign-protocol.md``), and watches the runners' liveliness tokens so that a
runner that dies gives its trial back at once instead of at its lease deadline.
All Zenoh work happens in this module's loop; callbacks only queue events.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections import deque
from pathlib import Path
from typing import TextIO

import zenoh

from services.trials.leases import LeaseBook
from services.trials.progress import Progress
from services.trials.spec import CampaignSpec
from shared import campaign_messages as cm
from shared import messages as m
from shared.bus import StopFlag
from shared.keys import campaign_key
from shared.results import JsonLines, write_bytes_atomic

log = logging.getLogger("zencomp.coordinator")
DONE_GRACE_S = 1.0  # keep answering "done" this long so runners can leave cleanly


class Coordinator:
    """One campaign's coordinator on an open session."""

    def __init__(self, session: zenoh.Session, name: str, spec: CampaignSpec, out: Path,
                 lease_s: float, stream: TextIO) -> None:
        self.session, self.name, self.spec, self.out = session, name, spec, out
        self.journal = JsonLines(out / "trials.jsonl")
        specs = spec.trial_specs()
        wanted = {s.trial_id for s in specs}
        done = {r["trial_id"] for r in self.journal.records()} & wanted
        self.book = LeaseBook(specs, done, lease_s)
        self.runners: set[str] = set()
        self._events: deque[tuple[bool, str]] = deque()  # (gone, runner)
        self._queries: deque[tuple[str, zenoh.Query]] = deque()
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self.progress = Progress(len(specs), len(done), stream,
                                 label=lambda: f"{len(self.runners)} runner(s) live")
        log.info("campaign %s: %d trials, %d already done", name, len(specs), len(done))

    def _on_liveliness(self, sample: zenoh.Sample) -> None:
        runner = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            self._events.append((sample.kind == zenoh.SampleKind.DELETE, runner))
        self._wake.set()

    def _queue(self, kind: str):
        def on_query(query: zenoh.Query) -> None:  # no Zenoh calls here: the loop replies
            self._queries.append((kind, query))
            self._wake.set()
        return on_query

    def _drain_liveliness(self) -> None:
        with self._lock:
            events, self._events = list(self._events), deque()
        for gone, runner in events:
            if gone:
                self.runners.discard(runner)
                freed = self.book.release_runner(runner)
                if freed:
                    log.warning("runner %s left; trials %s go back to the queue", runner,
                                ", ".join(freed))
            else:
                self.runners.add(runner)

    def _answer_lease(self, query: zenoh.Query, key: str) -> None:
        try:
            request = cm.LeaseRequest.from_bytes(query.payload.to_bytes() if query.payload
                                                else b"")
        except m.MessageError as exc:
            query.reply_err(str(exc).encode())
            return
        lease = self.book.grant(request.runner, time.monotonic())
        if lease is not None:
            reply = cm.TrialLease(t=0.0, status="trial", lease_id=lease.lease_id,
                                 trial_json=json.dumps(lease.trial.__dict__),
                                 lease_s=self.book.lease_s)
            log.debug("lease %s -> %s", lease.lease_id, request.runner)
        else:
            status = "done" if self.book.finished else "wait"
            reply = cm.TrialLease(t=0.0, status=status, lease_id="", trial_json="",
                                 lease_s=self.book.lease_s)
        query.reply(key, reply.to_bytes())

    def _answer_report(self, query: zenoh.Query, key: str) -> None:
        try:
            report = cm.TrialReport.from_bytes(query.payload.to_bytes() if query.payload
                                              else b"")
            result = json.loads(report.result_json)
        except (m.MessageError, ValueError) as exc:
            query.reply_err(str(exc).encode())
            return
        accepted, reason = self.book.complete(report.trial_id)
        if accepted and result.get("trial_id") != report.trial_id:
            accepted, reason = False, "result is for another trial"
        if accepted:
            # the map first: the journal line is the commit, so a kill between the two
            # reruns the trial instead of leaving a recorded trial without its map
            if report.map_png:
                write_bytes_atomic(self.out / "maps" / f"{report.trial_id}.png", report.map_png)
            self.journal.append(result)
            self.progress.step()
        else:
            log.info("report for %s from %s ignored: %s", report.trial_id, report.runner, reason)
        query.reply(key, cm.TrialAck(t=0.0, trial_id=report.trial_id, accepted=int(accepted),
                                    reason=reason).to_bytes())

    def serve(self, stop: StopFlag) -> bool:
        """Run until every trial is recorded (True) or a stop is requested (False)."""
        lease_key = campaign_key(self.name, "lease")
        report_key = campaign_key(self.name, "report")
        leases = self.session.declare_queryable(lease_key, self._queue("lease"))
        reports = self.session.declare_queryable(report_key, self._queue("report"))
        alive = self.session.liveliness().declare_subscriber(
            campaign_key(self.name, "runners/*"), self._on_liveliness, history=True)
        self.progress.draw()
        finished_at: float | None = None
        try:
            while not stop.is_set():
                self._wake.wait(0.1)
                self._wake.clear()
                self._drain_liveliness()
                # reports first, so a finished trial is never leased out again
                pending = sorted(self._drain_queries(), key=lambda kq: kq[0] != "report")
                for kind, query in pending:
                    with query:
                        if kind == "report":
                            self._answer_report(query, report_key)
                        else:
                            self._answer_lease(query, lease_key)
                if self.book.finished:
                    finished_at = finished_at or time.monotonic()
                    if time.monotonic() - finished_at > DONE_GRACE_S:
                        break
        finally:
            alive.undeclare()
            reports.undeclare()
            leases.undeclare()
            self.journal.close()
        return self.book.finished

    def _drain_queries(self) -> list[tuple[str, zenoh.Query]]:
        out = []
        while self._queries:
            out.append(self._queries.popleft())
        return out

    def results(self) -> list[dict]:
        """The recorded results in campaign order (the task writes the summary from them)."""
        by_id = {r["trial_id"]: r for r in JsonLines(self.out / "trials.jsonl").records()}
        return [by_id[s.trial_id] for s in self.spec.trial_specs() if s.trial_id in by_id]
