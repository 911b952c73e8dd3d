"""Lease bookkeeping of distributed campaigns (pure logic, explicit time)."""

from __future__ import annotations

import pytest

from services.trials.campaign import CampaignSpec
from services.trials.leases import LeaseBook

SPECS = CampaignSpec(worlds=("simple",), trials=3, seed=2, duration_s=10.0).trial_specs()
IDS = [s.trial_id for s in SPECS]


def test_trials_are_granted_once_in_order_until_all_are_leased() -> None:
    book = LeaseBook(SPECS, set(), lease_s=10.0)
    granted = [book.grant(r, 0.0) for r in ("a", "b", "c")]
    assert [g.trial.trial_id for g in granted] == IDS
    assert book.grant("d", 1.0) is None and not book.finished


def test_an_expired_lease_is_granted_again_and_a_late_duplicate_is_ignored() -> None:
    book = LeaseBook(SPECS[:1], set(), lease_s=10.0)
    first = book.grant("a", 0.0)
    assert book.grant("b", 9.9) is None
    second = book.grant("b", 10.0)
    assert second.trial == first.trial and second.lease_id != first.lease_id
    assert book.reissued == 1
    assert book.complete(IDS[0]) == (True, "")
    assert book.complete(IDS[0]) == (False, "duplicate: already recorded")  # the late one
    assert book.finished


def test_a_departed_runner_gives_its_trials_back_at_once() -> None:
    book = LeaseBook(SPECS, set(), lease_s=1000.0)
    book.grant("a", 0.0)
    book.grant("b", 0.0)
    assert book.release_runner("a") == [IDS[0]]
    assert book.grant("c", 1.0).trial.trial_id == IDS[0]
    assert book.leased_to() == {IDS[0]: "c", IDS[1]: "b"}


def test_resume_skips_done_trials_and_rejects_strangers() -> None:
    book = LeaseBook(SPECS, {IDS[0], "not-ours"}, lease_s=5.0)
    assert book.grant("a", 0.0).trial.trial_id == IDS[1]
    assert book.complete("coverage-box9-paper-000")[0] is False
    with pytest.raises(ValueError):
        LeaseBook(SPECS, set(), lease_s=0.0)
