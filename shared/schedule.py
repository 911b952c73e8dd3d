"""Sim-time rates: the control period, the trial length, and a once-per-period schedule.

Sensors sense and controllers decide once per control period of sim time (10 Hz,
as the original components ran); a trial lasts three minutes of sim time, as the
original evaluation did. Every other module takes these two numbers from here.
"""

from __future__ import annotations

import math

from shared.config import ConfigError

TICK_HZ = 60  # the sim's state messages (clock, pose, odometry) per sim second
CONTROL_PERIOD_S = 0.1
TRIAL_DURATION_S = 180.0
TOLERANCE_S = 1e-9  # sim times closer than this are the same instant


class PeriodSchedule:
    """Picks the first sim time at or after each ``period_s`` slot (0, p, 2p, ...).

    The same rule runs in the lock-step harness and behind the bus, so a part does
    its work at the same instants in both. Time going back by more than a period
    and a half (the sim restarted) starts the schedule afresh.
    """

    def __init__(self, period_s: float) -> None:
        if not period_s > 0:
            raise ConfigError(f"period_s must be > 0, got {period_s}")
        self.period_s = period_s
        self.next_t: float | None = None

    def would_be_due(self, t: float) -> bool:
        """What :meth:`due` would answer for ``t``, without claiming anything."""
        if self.next_t is None or t < self.next_t - 1.5 * self.period_s:
            return True
        return t >= self.next_t - TOLERANCE_S

    def due(self, t: float) -> bool:
        """True if ``t`` is the first time seen in its slot (and claims the slot)."""
        if self.next_t is not None and t < self.next_t - 1.5 * self.period_s:
            self.next_t = None
        if self.next_t is not None and t < self.next_t - TOLERANCE_S:
            return False
        self.next_t = (math.floor(t / self.period_s + TOLERANCE_S) + 1) * self.period_s
        return True
