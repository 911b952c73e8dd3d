"""Synchronous trials: the world runs in lock-step here, the controller is another program.

The trial publishes what its parts produce on the live keys (``robot/<id>/...``,
as a running robot would) and, each control period, waits for the controller's
``cmd/auto`` answering the scan just published (same ``t``) before the simulator
advances. So a controller in any language, using only Zenoh and msgpack, is
scored deterministically and as fast as it answers. The handshake is in
``docs/sync-trials.md``.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping

import zenoh

from shared import keys
from shared import messages as m
from shared.bus import Bus
from shared.bus.inbox import Inbox
from shared.config import ConfigError
from shared.keys import Topic
from shared.robot import Twist
from shared.roles.controller import Decision
from shared.roles.plugin import DEFAULT_NEEDS, SOURCES, ControllerError
from shared.schedule import CONTROL_PERIOD_S

log = logging.getLogger("zencomp.sync")
CONTROLLER_SERVICE = "controller"  # the liveliness token a sync controller holds


class BusSink:
    """Publishes every routed message on the live keys, but the trial's own commands."""

    def __init__(self, bus: Bus) -> None:
        self.bus = bus

    def __call__(self, topic: Topic, msg: m.Message) -> None:
        if topic is not keys.CMD_AUTO:  # the answer came from the controller already
            self.bus.publish(topic, msg)


class BusController:
    """A controller part whose decisions arrive over Zenoh, one per published scan."""

    period_s = CONTROL_PERIOD_S

    def __init__(self, bus: Bus, timeout_s: float, needs: tuple[str, ...] = DEFAULT_NEEDS
                 ) -> None:
        if timeout_s <= 0:
            raise ConfigError("--sync-timeout-s must be > 0")
        self.bus, self.timeout_s = bus, timeout_s
        self.inputs = tuple(SOURCES[n] for n in needs)
        self.answers: Inbox = bus.inbox(keys.CMD_AUTO, latest=False)
        self.stale = 0
        self.wait_s: list[float] = []

    def step(self, t: float, latest: Mapping[Topic, m.Message]) -> Decision:
        t0 = time.perf_counter()
        deadline = t0 + self.timeout_s
        while True:
            answer = self.answers.recv(max(0.0, deadline - time.perf_counter()))
            if answer is not None and answer.t == t:
                self.wait_s.append(time.perf_counter() - t0)
                return Decision(Twist(answer.vx, answer.vy, answer.wz))
            if answer is not None:
                self.stale += 1  # an answer to an earlier scan, or to another trial
                continue
            if time.perf_counter() >= deadline:
                raise ControllerError(
                    f"no cmd/auto with t={t!r} within {self.timeout_s:g} s: the sync "
                    f"controller stopped answering (answers to other scans: {self.stale})")

    def close(self) -> None:
        self.answers.close()


def wait_for_controller(session: zenoh.Session, robot_id: str, timeout_s: float) -> None:
    """Block until a controller holds ``zencomp/alive/<id>/controller``, or fail clearly."""
    key = keys.alive_key(robot_id, CONTROLLER_SERVICE)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if list(session.liveliness().get(key, timeout=1.0)):
            time.sleep(0.1)  # its subscriptions were declared before the token; let them land
            return
        time.sleep(0.1)
    raise ControllerError(f"no sync controller on the bus: nobody holds {key} after "
                          f"{timeout_s:g} s (start it first; see docs/sync-trials.md)")


def announce(bus: Bus, trial_id: str, seed: int, world: str) -> None:
    """Tell the controller a trial begins (it resets its state and reseeds)."""
    bus.publish(keys.SYNC_TRIAL, m.SyncTrial(t=0.0, trial_id=trial_id, seed=seed, world=world))


def run_sync_trial(spec, bus: Bus, timeout_s: float, startup_s: float,
                   out_dir=None) -> dict:
    """One trial of ``spec`` (its controller field ``bus``) driven over Zenoh."""
    from services.core.registry import TASKS
    from services.trials.lockstep import run_task
    wait_for_controller(bus.session, bus.robot_id, startup_s)
    controller = BusController(bus, timeout_s)  # closed by the trial with its other parts
    announce(bus, spec.trial_id, spec.seed, spec.world)
    result = run_task(TASKS.get(spec.task), spec, out_dir, [BusSink(bus)],
                      controller=controller)
    waits = sorted(controller.wait_s) or [0.0]
    result["sync"] = {"answers": len(controller.wait_s), "stale": controller.stale,
                      "wait_ms_p50": round(1e3 * waits[len(waits) // 2], 3),
                      "wait_ms_p99": round(1e3 * waits[min(len(waits) - 1,
                                                           int(0.99 * len(waits)))], 3)}
    return result
