"""``zencomp teleop``: keys to commands, and the real program in a pseudo-terminal."""

from __future__ import annotations

import os
import pty
import subprocess
import sys
import threading
import time

import msgpack
import pytest
import zenoh

from services.cli.teleop import FAST, HOLD_S, SLOW, KeyTeleop
from tests.conftest import ROOT, client_config, free_port


def test_keys_give_commands_and_a_held_key_times_out() -> None:
    t = KeyTeleop()
    assert t.tick(0.0) is None  # nothing pressed: nothing sent
    t.key("w", 0.0)
    assert t.tick(0.1).vx == SLOW[0]
    t.key("A", 0.2)
    assert t.tick(0.3).vy == FAST[0] and t.command.vx == 0.0
    t.key("e", 0.4)
    assert t.tick(0.5).wz == -SLOW[1]
    assert t.tick(0.4 + HOLD_S + 0.05).is_zero()  # the key is no longer repeating
    assert t.tick(0.4 + HOLD_S + 0.15) is None  # one stop, then silence


def test_x_toggles_the_emergency_stop() -> None:
    t = KeyTeleop()
    t.key("w", 0.0)
    assert t.key("x", 0.1) is True and t.tick(0.2).is_zero()
    assert t.key("x", 0.3) is False


@pytest.mark.integration
def test_the_program_in_a_terminal_publishes_commands_and_the_stop(services) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    services("router", "--listen", endpoint)
    got: list[tuple[str, dict]] = []
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        with lock:
            got.append((str(sample.key_expr), msgpack.unpackb(sample.payload.to_bytes())))

    with zenoh.open(client_config(endpoint)) as session:
        sub = session.declare_subscriber("robot/r0/cmd/**", on_sample)
        main, child = pty.openpty()
        proc = subprocess.Popen([sys.executable, "-m", "services", "teleop", "--connect",
                                 endpoint], cwd=ROOT, stdin=child, stdout=child, stderr=child)
        try:
            time.sleep(2.0)
            for _ in range(5):
                os.write(main, b"w")
                time.sleep(0.1)
            time.sleep(HOLD_S + 0.3)
            os.write(main, b"x")
            time.sleep(0.5)
            os.write(main, b"\x03")
            proc.wait(timeout=10)
        finally:
            proc.kill()
            os.close(main)
            os.close(child)
        sub.undeclare()
    teleop = [d for k, d in got if k.endswith("cmd/teleop")]
    estop = [d for k, d in got if k.endswith("cmd/estop")]
    assert any(d["vx"] == SLOW[0] for d in teleop)
    assert teleop[-1]["vx"] == 0.0  # the hold timed out, and quitting sends a stop
    assert estop and estop[-1]["engaged"] == 1
    assert proc.returncode == 0
