"""Holes in what an evaluator was fed: evidence that it, the sim or the bus stalled.

An evaluator judges the robot from the simulator's poses. Where they stop for a while
(the evaluator paused, the router restarted, a flood dropped them), whatever happened
then is unknown. :class:`GapWatch` finds such holes in the poses' own sim time and in
their sequence numbers (messages the bus numbered but that never arrived), so a result
says how much of its trial it never saw, and is invalid when that is too much.

:class:`DriveWatch` finds the other kind of hole: the sim's own word (``driven_by`` on
each pose) that the base of an autonomous trial had no fresh command, so it braked or
stood. Its controller, a sensor the controller waits for, or the bus stalled; the
robot's figures are then those of a robot that was stopped, not of its controller.
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.config import check_numbers, doc


@dataclass(frozen=True)
class GapConfig:
    """When a hole counts, and when it makes the trial invalid."""

    gap_s: float = doc(0.5, "a hole in the poses longer than this (sim time) is a gap: "
                            "30 of the sim's pose periods, 5 control periods")
    max_total_s: float = doc(1.0, "gaps adding up to more than this make the trial invalid")
    max_undriven_s: float = doc(0.5, "an autonomous trial's base without a fresh command for "
                                     "longer than this in all makes it invalid (the auto "
                                     "command's timeout is 0.25 s)")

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
        self._last_hole: tuple[float, float] = (0.0, 0.0)

    def see(self, t: float, seq: int | None = None) -> bool:
        """Take the next pose's sim time (and bus number); False after a hole."""
        if seq is not None and self.last_seq is not None and seq > self.last_seq + 1:
            self.lost += seq - self.last_seq - 1
        if seq is not None:
            self.last_seq = seq
        last = self.last_t
        self.last_t = t if last is None else max(last, t)
        if last is None or t - last <= self.config.gap_s:
            return True
        self.count += 1
        self.total_s += t - last
        self._last_hole = (last, t)
        return False

    @property
    def reason(self) -> str | None:
        """Why the trial is invalid, once the holes add up to too much."""
        if self.total_s <= self.config.max_total_s:
            return None
        since, until = self._last_hole
        return (f"no pose for {self.total_s:.2f} s of sim time in {self.count} gap(s), the "
                f"last from t={since:.2f} to {until:.2f} s: what the robot did then is unknown")

    def result(self) -> dict:
        """``gaps`` for a trial's result."""
        return {"count": self.count, "total_s": round(self.total_s, 6), "lost": self.lost}


class DriveWatch:
    """Sim time an autonomous trial's base went without a fresh command, from the poses."""

    def __init__(self, config: GapConfig | None = None) -> None:
        self.config = config or GapConfig()
        self.count, self.total_s = 0, 0.0
        self.auto = False  # driven by a controller at some point: an autonomous trial
        self.last_t: float | None = None
        self._undriven = False
        self._last_t_undriven = 0.0

    def see(self, t: float, driven_by: str) -> None:
        undriven = self.auto and not driven_by
        self.auto = self.auto or driven_by == "auto"
        last, self.last_t = self.last_t, t
        if last is None or t <= last or t - last > self.config.gap_s:
            self._undriven = undriven  # a hole is the gap watch's to count
            return
        if undriven and not self._undriven:
            self.count += 1
        if self._undriven:
            self.total_s += t - last
            self._last_t_undriven = t
        self._undriven = undriven

    @property
    def reason(self) -> str | None:
        """Why the trial is invalid, once the base went undriven too long."""
        if self.total_s <= self.config.max_undriven_s:
            return None
        return (f"the base had no fresh command for {self.total_s:.2f} s of sim time in "
                f"{self.count} span(s), the last up to t={self._last_t_undriven:.2f} s: its "
                "controller, a sensor it waits for, or the bus stalled")

    def result(self) -> dict:
        """``undriven`` for a trial's result."""
        return {"count": self.count, "total_s": round(self.total_s, 6)}
