"""One bad message costs one message: a raising handler is counted and the service goes on."""

from __future__ import annotations

import logging
import signal
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from shared import keys
from shared import messages as m
from shared.bus import StopFlag
from shared.bus.service import serve, service_parser
from shared.faults import MARK, Faults
from tests.conftest import check_no_errors, client_config


def test_what_a_raising_handler_logs_fails_a_test_that_did_not_expect_it(caplog,
                                                                         request) -> None:
    """The line a guarded handler logs is the one the suite's check fails a test for
    (``check_no_errors``, run on every service's output), naming where and what."""
    with caplog.at_level(logging.ERROR, "zencomp.faults"), Faults("toy").guard("value %d", 0):
        _ = 10 // 0
    logged = caplog.text
    with pytest.raises(pytest.fail.Exception, match=r"toy \(log\): .*toy: .*\(value 0; 1 so far\)"):
        check_no_errors(request, {"toy (log)": logged})
    check_no_errors(request, {"toy (log)": "a log without a fault in it\n"})  # passes


def test_a_raising_message_is_counted_logged_once_per_interval_and_dropped(caplog) -> None:
    faults, handled = Faults("toy", interval_s=60.0), []
    with caplog.at_level(logging.ERROR, "zencomp.faults"):
        for value in (1, 0, 2, 0, 3):
            with faults.guard("value %d", value):
                handled.append(10 // value)
    assert handled == [10, 5, 3] and faults.errors == 2
    logged = [r for r in caplog.records if MARK in r.getMessage()]
    assert len(logged) == 1 and logged[0].exc_info[0] is ZeroDivisionError
    assert "value 0" in logged[0].getMessage()


def test_exceptions_that_are_not_a_messages_fault_pass() -> None:
    faults = Faults("toy", passes=(KeyError,))
    with pytest.raises(KeyError), faults.guard("x"):
        raise KeyError("the controller itself is broken")
    assert faults.errors == 0


class Fragile:
    """A node that raises on a pose beyond x = 5 m and echoes every other one as a command."""

    name = "fragile"
    inputs = (keys.POSE,)
    latest_only = False
    done = False

    def receive(self, topic, msg):
        if msg.x > 5.0:
            raise RuntimeError("a bug that one message triggers")
        return [(keys.CMD_AUTO, m.VelocityCommand(t=msg.t, vx=0.1, vy=0.0, wz=0.0))]

    def close(self) -> None:
        pass


@pytest.mark.integration
@pytest.mark.expect_errors
def test_a_served_node_that_raises_on_one_message_goes_on_and_counts_it(router) -> None:
    args = service_parser("fragile", "").parse_args(["--connect", router])
    stop = StopFlag()
    report: list = []
    server = threading.Thread(target=lambda: report.append(serve(Fragile(), args, stop)))
    server.start()
    commands: list[float] = []
    statuses: list[m.ServiceStatus] = []
    try:
        with zenoh.open(client_config(router)) as session:
            subs = [session.declare_subscriber(keys.CMD_AUTO.key("r0"), lambda s: commands.append(
                        m.VelocityCommand.from_bytes(s.payload.to_bytes()).t)),
                    session.declare_subscriber("robot/r0/fragile/status", lambda s: statuses.append(
                        m.ServiceStatus.from_bytes(s.payload.to_bytes())))]
            deadline = time.monotonic() + 20
            while not any(r.ok for r in session.liveliness().get("zencomp/alive/r0/fragile",
                                                                  timeout=1.0)):
                assert time.monotonic() < deadline, "the node never came up"
            for k, x in enumerate((1.0, 9.0, 2.0, 9.0, 3.0)):
                session.put(keys.POSE.key("r0"), m.Pose(t=float(k), x=x, y=0.0, yaw=0.0, vx=0.0,
                                                        vy=0.0, wz=0.0).to_bytes())
                time.sleep(0.05)
            deadline = time.monotonic() + 10
            while not (len(commands) == 3 and statuses and statuses[-1].errors == 2):
                assert time.monotonic() < deadline, (commands, statuses[-1:])
                time.sleep(0.05)
            for sub in subs:
                sub.undeclare()
    finally:
        stop.set()
        server.join(timeout=10)
    assert sorted(commands) == [0.0, 2.0, 4.0]  # every message but the two that raised
    assert report[0].errors == 2 and report[0].received == 5


# a service whose body never looks at its stop flag, as a close that never returns would
STUCK_SERVICE = """
import sys, time
from shared.bus.service import run_service
def body(stop):
    print("ready", flush=True)
    while True:
        time.sleep(0.05)
sys.exit(run_service("INFO", body))
"""


def test_a_service_stuck_after_sigterm_ends_itself_with_its_stacks_on_stderr() -> None:
    """A shutdown that hangs is cut by the service's own limit, before any SIGKILL."""
    proc = subprocess.Popen([sys.executable, "-c", STUCK_SERVICE], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "ready"
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 1, err
    assert "Timeout" in err and "in body" in err  # faulthandler's dump names the stuck frame
