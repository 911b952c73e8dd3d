"""Messages a campaign mirrors onto Zenoh (``zencomp campaign --publish``).

Any Zenoh client can follow a campaign wherever its trials run: its progress after
each recorded trial, and each trial's result. The keys are in :mod:`shared.keys`.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.messages import Message, wire_field

JSON_MAX_CHARS = 1 << 20  # a trial result as JSON
MAX_TRIALS = 10_000_000


@dataclass(frozen=True, kw_only=True)
class CampaignProgress(Message):
    """How far a campaign is, after each trial it records."""

    done: int = wire_field("", "trials recorded, this run and earlier ones", lo=0, hi=MAX_TRIALS)
    total: int = wire_field("", "trials in the campaign", lo=0, hi=MAX_TRIALS)
    failed: int = wire_field("", "recorded trials whose controller failed", lo=0, hi=MAX_TRIALS)
    trial_id: str = wire_field("", "the trial just recorded")


@dataclass(frozen=True, kw_only=True)
class TrialOutcome(Message):
    """One recorded trial: its id and its result line."""

    trial_id: str = wire_field("", "trial id")
    result_json: str = wire_field("", "the result as recorded in trials.jsonl (JSON)",
                                  max_len=JSON_MAX_CHARS)
