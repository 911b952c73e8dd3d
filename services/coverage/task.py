"""The coverage task (the original Activity 1): sweep a room, scored from ground truth.

Its evaluator, :class:`CoverageTrial`, wraps :class:`CoverageEvaluator` as an
evaluator part: it starts the trial at the first pose it is fed, samples poses and
counts contacts, publishes ``coverage/stats`` once per sim second, and draws the map.
"""

from __future__ import annotations

from services.coverage.evaluator import CoverageConfig, CoverageEvaluator
from services.coverage.render import render_map
from services.coverage.summary import COVERAGE_SUMMARY
from shared import keys
from shared import messages as m
from shared.config import ConfigError
from shared.geometry import Pose2D
from shared.results import encode_png
from shared.roles.node import Output
from shared.roles.task import Task
from shared.schedule import TOLERANCE_S
from shared.world import World

STATS_PERIOD_S = 1.0  # coverage/stats, in sim seconds


class CoverageTrial:
    """The coverage evaluator part: ``sim/pose`` and ``sim/contact`` in, stats out."""

    inputs = (keys.POSE, keys.CONTACT)

    def __init__(self, world: World, config: CoverageConfig) -> None:
        self.world, self.config = world, config
        self.ev: CoverageEvaluator | None = None
        self.refused_starts = 0  # first poses no robot can be at (off the floor, in a box)
        self._next_stats_t = 0.0
        self._final_sent = False

    @property
    def done(self) -> bool:
        return self.ev is not None and self.ev.done

    @property
    def started(self) -> bool:
        """Whether a pose has started the trial (the node takes its start from it)."""
        return self.ev is not None

    def wants_at(self, topic: keys.Topic, t: float) -> bool:
        """False for a pose between two samples and two stats (5 poses in 6): ignored."""
        if topic != keys.POSE or self.ev is None:
            return True
        ev = self.ev
        return not self._final_sent and (ev.due(t) or ev.done
                                         or t >= self._next_stats_t - TOLERANCE_S)

    def feed(self, topic: keys.Topic, msg: m.Message) -> list[Output]:
        if isinstance(msg, m.Contact):
            if self.ev is not None and not self.ev.done:
                self.ev.add_contacts(1)
            return []
        if not isinstance(msg, m.Pose) or not self.wants_at(topic, msg.t):
            return []
        pose = Pose2D(msg.x, msg.y, msg.yaw)
        if self.ev is None:  # the trial starts at the first pose the robot can be at
            try:
                self.ev = CoverageEvaluator(self.world, pose, self.config)
            except ConfigError:
                self.refused_starts += 1
                return []
            self._next_stats_t = msg.t
        self.ev.update(msg.t, pose)
        if msg.t < self._next_stats_t - TOLERANCE_S and not self.ev.done:
            return []
        self._next_stats_t += STATS_PERIOD_S
        self._final_sent = self.ev.done
        return [(keys.COVERAGE_STATS, self.stats(msg.t))]

    def stats(self, t: float) -> m.CoverageStats:
        ev = self.ev
        assert ev is not None, "no pose received yet"
        return m.CoverageStats(t=t, elapsed=ev.elapsed_s, remaining=ev.remaining_s,
                               tiles_pct=ev.tiles_pct, swept_pct=ev.swept_pct,
                               distance_m=ev.distance_m, contacts=ev.contacts)

    def progress(self) -> dict:
        """The running figures (for a learning environment's reward and info)."""
        ev = self.ev
        if ev is None:
            return {"swept_m2": 0.0, "swept_pct": 0.0, "tiles_pct": 0.0, "contacts": 0,
                    "elapsed_s": 0.0}
        swept_pct = ev.swept_pct
        return {"swept_m2": swept_pct / 100.0 * ev.reachable_m2, "swept_pct": swept_pct,
                "tiles_pct": ev.tiles_pct, "contacts": ev.contacts, "elapsed_s": ev.elapsed_s}

    def result(self) -> dict:
        if self.ev is None:
            return {"sim_duration_s": 0.0}
        return self.ev.result()

    def artefacts(self, title: str) -> dict[str, bytes]:
        if self.ev is None:
            return {}
        ev = self.ev
        return {".png": encode_png(render_map(
            ev, f"{title}  tiles {ev.tiles_pct:.1f}%  swept {ev.swept_pct:.1f}%"))}


def coverage_evaluator(world: World, duration_s: float) -> CoverageTrial:
    return CoverageTrial(world, CoverageConfig(duration_s=duration_s))


COVERAGE = Task(name="coverage", sensors=("lidar",), controller="sweep",
                evaluator=coverage_evaluator, service="coverage", summary=COVERAGE_SUMMARY,
                description="sweep a room for 3 minutes; tiles visited and floor swept",
                score=("swept_pct", True))
