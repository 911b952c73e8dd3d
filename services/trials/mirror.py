"""Mirrors a lock-step trial onto Zenoh so anyone can watch a fast trial live.

Keys: ``trials/<campaign>/<trial>/robot/<id>/...``, with the same messages as a
live run (pose, odom, clock, contact, scan, cmd/auto, controller/state, coverage/stats).
"""

from __future__ import annotations

import numpy as np
import zenoh

from services.controller.sweep import Decision
from services.coverage.evaluator import CoverageEvaluator
from services.coverage.wire import stats_message
from services.sim.simulator import RobotState
from services.sim.wire import state_messages
from services.trials.lockstep import LIDAR
from shared import keys
from shared import messages as m
from shared.bus import Bus
from shared.keys import robot_prefix


class TrialMirror:
    """An observer for :func:`run_trial` that publishes what the trial computes."""

    def __init__(self, session: zenoh.Session, campaign: str, trial_id: str,
                 robot_id: str = keys.DEFAULT_ROBOT_ID) -> None:
        robot_prefix(campaign)  # same character rules as robot ids
        robot_prefix(trial_id)
        self.bus = Bus(session, robot_id, prefix=f"trials/{campaign}/{trial_id}/")
        self._next_stats_t = 0.0

    def __call__(self, state: RobotState, points: np.ndarray | None,
                 decision: Decision | None, ev: CoverageEvaluator) -> None:
        bus, t = self.bus, state.t
        if points is not None and decision is not None:
            bus.publish(keys.SCAN, m.LidarScan(t=t, seq=bus.next_seq(keys.SCAN), n=len(points),
                                               points=points, layers=LIDAR.layers,
                                               range_max=LIDAR.range_max_m))
            bus.publish(keys.CMD_AUTO, m.VelocityCommand(
                t=t, seq=bus.next_seq(keys.CMD_AUTO), vx=decision.vx, vy=decision.vy,
                wz=decision.wz))
            bus.publish(keys.CONTROLLER_STATE, m.ControllerState(
                t=t, seq=bus.next_seq(keys.CONTROLLER_STATE), state=decision.state,
                vx=decision.vx, vy=decision.vy, wz=decision.wz))
            return
        for topic, msg in state_messages(state, 0.0, bus.next_seq):
            bus.publish(topic, msg)
        if t >= self._next_stats_t - 1e-9:
            bus.publish(keys.COVERAGE_STATS, stats_message(ev, t,
                                                           bus.next_seq(keys.COVERAGE_STATS)))
            self._next_stats_t += 1.0
