"""Who runs which trial in a distributed campaign: leases with deadlines (pure logic).

A trial is handed to one runner at a time under a lease. A lease that is not
completed by its deadline, or whose runner disappears, makes the trial available
again. The first result for a trial is kept; later ones are duplicates. Time is
passed in by the caller (the coordinator's monotonic clock), never read here.
"""

from __future__ import annotations

from dataclasses import dataclass

from services.trials.spec import TrialSpec
from shared.config import ConfigError


@dataclass(frozen=True)
class Lease:
    """One hand-out of a trial to a runner."""

    lease_id: str
    trial: TrialSpec
    runner: str
    deadline_s: float


class LeaseBook:
    """Pending, leased and done trials of one campaign."""

    def __init__(self, specs: list[TrialSpec], done: set[str], lease_s: float) -> None:
        if lease_s <= 0:
            raise ConfigError(f"lease_s must be > 0, got {lease_s}")
        self.lease_s = lease_s
        self.specs = {s.trial_id: s for s in specs}
        self.order = [s.trial_id for s in specs]
        self.done: set[str] = set(done) & set(self.specs)
        self.leases: dict[str, Lease] = {}  # trial id -> current lease
        self._issued = 0
        self.reissued = 0  # leases granted again after their deadline passed
        self.revoked = 0   # leases dropped because their runner went away

    @property
    def finished(self) -> bool:
        return len(self.done) == len(self.specs)

    def grant(self, runner: str, now_s: float) -> Lease | None:
        """The next trial for ``runner``: never-leased first, then expired; None if none."""
        for trial_id in self.order:
            if trial_id in self.done:
                continue
            current = self.leases.get(trial_id)
            if current is not None and current.deadline_s > now_s:
                continue
            if current is not None:
                self.reissued += 1
            self._issued += 1
            lease = Lease(f"{trial_id}#{self._issued}", self.specs[trial_id], runner,
                          now_s + self.lease_s)
            self.leases[trial_id] = lease
            return lease
        return None

    def complete(self, trial_id: str) -> tuple[bool, str]:
        """Record a result; (False, reason) for an unknown trial or a duplicate."""
        if trial_id not in self.specs:
            return False, "not a trial of this campaign"
        if trial_id in self.done:
            return False, "duplicate: already recorded"
        self.done.add(trial_id)
        self.leases.pop(trial_id, None)
        return True, ""

    def release_runner(self, runner: str) -> list[str]:
        """Free the trials leased to a runner that went away; returns their ids."""
        freed = [tid for tid, lease in self.leases.items() if lease.runner == runner]
        for tid in freed:
            del self.leases[tid]
        self.revoked += len(freed)
        return freed

    def leased_to(self) -> dict[str, str]:
        """Trial id -> runner for every lease still open."""
        return {tid: lease.runner for tid, lease in self.leases.items()}
