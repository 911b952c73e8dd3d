"""Coverage progress as a wire message (pure: builds it, publishes nothing)."""

from __future__ import annotations

from services.coverage.evaluator import CoverageEvaluator
from shared import messages as m


def stats_message(ev: CoverageEvaluator, t: float, seq: int) -> m.CoverageStats:
    return m.CoverageStats(t=t, seq=seq, elapsed=ev.elapsed_s, remaining=ev.remaining_s,
                           tiles_pct=ev.tiles_pct, swept_pct=ev.swept_pct,
                           distance_m=ev.distance_m, contacts=ev.contacts)
