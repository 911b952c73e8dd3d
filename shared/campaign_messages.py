"""Messages of the distributed campaign protocol (query payloads and replies).

See ``docs/campaign-protocol.md``; the keys are in :mod:`shared.keys`.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.messages import Message, wire_field
from shared.wire import MAX_PAYLOAD_BYTES

JSON_MAX_CHARS = 1 << 20  # a trial spec or result as JSON


@dataclass(frozen=True, kw_only=True)
class LeaseRequest(Message):
    """A campaign runner asking the coordinator for work (query payload)."""

    runner: str = wire_field("", "runner id, unique per process")


@dataclass(frozen=True, kw_only=True)
class TrialLease(Message):
    """The coordinator's answer: a trial to run, or wait, or done."""

    status: str = wire_field("", "trial, wait or done")
    lease_id: str = wire_field("", "id of this lease; empty unless status is trial")
    trial_json: str = wire_field("", "the trial spec as JSON; empty unless status is trial",
                                 max_len=JSON_MAX_CHARS)
    lease_s: float = wire_field("s", "wall time after which the trial is handed out again",
                                lo=0.0, hi=1e6)


@dataclass(frozen=True, kw_only=True)
class TrialReport(Message):
    """A runner's finished trial (query payload)."""

    trial_id: str = wire_field("", "trial id")
    lease_id: str = wire_field("", "the lease it ran under")
    runner: str = wire_field("", "runner id")
    result_json: str = wire_field("", "the trial result as JSON", max_len=JSON_MAX_CHARS)
    map_png: bytes = wire_field("", "the trial's PNG map", max_len=MAX_PAYLOAD_BYTES)


@dataclass(frozen=True, kw_only=True)
class TrialAck(Message):
    """The coordinator's receipt for a report: recorded, or why not."""

    trial_id: str = wire_field("", "trial id")
    accepted: int = wire_field("", "1 if recorded, 0 if a duplicate or unknown", lo=0, hi=1)
    reason: str = wire_field("", "why a report was not recorded", max_len=4096)
