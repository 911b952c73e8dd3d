"""A campaign runner: asks the coordinator for leases, runs the trials, reports results.

Any number of runners, on any machine that reaches the router, share one campaign.
Each holds a liveliness token so the coordinator sees it leave. Results are
deterministic, so a trial re-run elsewhere after a lost lease gives the same answer.
"""

from __future__ import annotations

import json
import logging
import os
import socket
import tempfile
from pathlib import Path

import zenoh

from services.trials.lockstep import run_trial
from services.trials.spec import TrialSpec
from shared import campaign_messages as cm
from shared import messages as m
from shared.bus import StopFlag
from shared.keys import campaign_key, runner_alive_key

log = logging.getLogger("zencomp.runner")
QUERY_TIMEOUT_S = 5.0


def default_runner_id() -> str:
    return f"{socket.gethostname()}-{os.getpid()}"


def _ask(session: zenoh.Session, key: str, payload: bytes, answer: type[m.Message]
         ) -> m.Message | None:
    """One query; the first well-formed reply, or None (no coordinator, or an error)."""
    for reply in session.get(key, payload=payload, timeout=QUERY_TIMEOUT_S):
        if reply.ok is None:
            log.warning("coordinator error: %s", reply.err.payload.to_bytes()[:200])
            continue
        try:
            return answer.from_bytes(reply.ok.payload.to_bytes())
        except m.MessageError as exc:
            log.warning("bad reply on %s: %s", key, exc)
    return None


class Runner:
    """Works on one campaign until it is done or a stop is requested."""

    def __init__(self, session: zenoh.Session, campaign: str, runner_id: str) -> None:
        self.session, self.campaign, self.runner_id = session, campaign, runner_id
        self.ran = 0
        self._tmp = Path(tempfile.mkdtemp(prefix="zencomp-runner-"))

    def _report(self, lease: cm.TrialLease, result: dict, stop: StopFlag) -> None:
        png = self._tmp / "maps" / f"{result['trial_id']}.png"
        report = cm.TrialReport(t=0.0, trial_id=result["trial_id"], lease_id=lease.lease_id,
                               runner=self.runner_id, result_json=json.dumps(result),
                               map_png=png.read_bytes() if png.exists() else b"")
        png.unlink(missing_ok=True)
        key = campaign_key(self.campaign, "report")
        while not stop.is_set():  # until the coordinator has it (it may be restarting)
            ack = _ask(self.session, key, report.to_bytes(), cm.TrialAck)
            if ack is not None:
                if not ack.accepted:
                    log.info("trial %s not recorded: %s", ack.trial_id, ack.reason)
                return
            stop.wait(1.0)

    def run(self, stop: StopFlag, exit_when_done: bool = True) -> int:
        token = self.session.liveliness().declare_token(
            campaign_key(self.campaign, f"runners/{self.runner_id}"))
        health = self.session.liveliness().declare_token(runner_alive_key(self.runner_id))
        request = cm.LeaseRequest(t=0.0, runner=self.runner_id).to_bytes()
        try:
            while not stop.is_set():
                lease = _ask(self.session, campaign_key(self.campaign, "lease"), request,
                             cm.TrialLease)
                if lease is None or lease.status == "wait":
                    stop.wait(0.25)
                    continue
                if lease.status == "done":
                    if exit_when_done:
                        break
                    stop.wait(2.0)
                    continue
                spec = TrialSpec(**json.loads(lease.trial_json))
                log.info("running %s (lease %s)", spec.trial_id, lease.lease_id)
                result = run_trial(spec, self._tmp)
                self.ran += 1
                self._report(lease, result, stop)
        finally:
            health.undeclare()
            token.undeclare()
        log.info("runner %s ran %d trial(s)", self.runner_id, self.ran)
        return self.ran
