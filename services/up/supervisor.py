"""When ``zencomp up`` restarts a crashed service, and when it gives up (pure: time passed in).

Like compose's ``restart: on-failure``: a service that exits with an error is
started again after a backoff that doubles from ``backoff_min_s`` to
``backoff_max_s``; more than ``max_per_minute`` crashes within a minute, or a usage
error (exit code 2: a restart would fail the same way), and the run gives up.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

from shared.config import ConfigError, check_numbers

USAGE_ERROR = 2  # what every zencomp service exits with on bad settings
WINDOW_S = 60.0


@dataclass(frozen=True)
class RestartPolicy:
    """How crashed services are restarted."""

    mode: str = "on-failure"   # or "no"
    backoff_min_s: float = 0.5
    backoff_max_s: float = 8.0
    max_per_minute: int = 5

    def __post_init__(self) -> None:
        check_numbers(self)
        if self.mode not in ("on-failure", "no"):
            raise ConfigError(f"--restart {self.mode!r}: use on-failure or no")
        if self.backoff_min_s > self.backoff_max_s:
            raise ConfigError("the restart backoff's minimum is above its maximum")


@dataclass
class Restarts:
    """One service's recent crashes."""

    policy: RestartPolicy
    times: deque = field(default_factory=deque)

    def delay_after_crash_s(self, now_s: float, code: int) -> float | None:
        """Seconds to wait before restarting after this crash, or None: give up."""
        if self.policy.mode == "no" or code == USAGE_ERROR:
            return None
        while self.times and self.times[0] < now_s - WINDOW_S:
            self.times.popleft()
        if len(self.times) >= self.policy.max_per_minute:
            return None
        self.times.append(now_s)
        return min(self.policy.backoff_max_s,
                   self.policy.backoff_min_s * 2 ** (len(self.times) - 1))

    @property
    def recent(self) -> int:
        return len(self.times)
