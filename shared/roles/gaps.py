"""Holes in what an evaluator was fed: evidence that it, the sim or the bus stalled.

An evaluator judges the robot from the simulator's poses. Where they stop for a while
(the evaluator paused, the router restarted, a flood dropped them), whatever happened
then is unknown. :class:`GapWatch` finds such holes in the poses' own sim time and in
their sequence numbers (messages the bus numbered but that never arrived), so a result
says how much of its trial it never saw, and is invalid when that is too much.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.config import check_numbers, doc


@dataclass(frozen=True)
class GapConfig:
    """When a hole counts, and when it makes the trial invalid."""

    gap_s: float = doc(0.5, "a hole in the poses longer than this (sim time) is a gap: "
                            "30 of the sim's pose periods, 5 control periods")
    max_total_s: float = doc(2.0, "gaps adding up to more than this make the trial invalid")

    def __post_init__(self) -> None:
        check_numbers(self)


class GapWatch:
    """Counts the holes in one stream of poses of one sim run."""

    def __init__(self, config: GapConfig | None = None) -> None:
        self.config = config or GapConfig()
        self.count, self.total_s = 0, 0.0
        self.lost = 0  # poses numbered by the bus that never arrived
        self.last_t: float | None = None
        self.last_seq: int | None = None
        self.reason: str | None = None

    def see(self, t: float, seq: int | None = None) -> bool:
        """Take the next pose's sim time (and bus number); False after a hole."""
        if seq is not None and self.last_seq is not None and seq > self.last_seq + 1:
            self.lost += seq - self.last_seq - 1
        if seq is not None:
            self.last_seq = seq
        last, self.last_t = self.last_t, t if self.last_t is None else max(self.last_t, t)
        if last is None or t - last <= self.config.gap_s:
            return True
        self.count += 1
        self.total_s += t - last
        if self.total_s > self.config.max_total_s and self.reason is None:
            self.reason = (f"no pose for {self.total_s:.2f} s of sim time in {self.count} "
                           f"gap(s), the last from t={last:.2f} to {t:.2f} s: what the "
                           "robot did then is unknown")
        return False

    def result(self) -> dict:
        """``gaps`` for a trial's result."""
        return {"count": self.count, "total_s": round(self.total_s, 6), "lost": self.lost}
