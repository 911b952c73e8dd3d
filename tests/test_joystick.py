"""The joystick bridge: the original's mapping on real event records, and the service on a FIFO."""

from __future__ import annotations

import math
import os
import threading
import time

import msgpack
import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from services.joystick.mapping import AXIS, BUTTON, EVENT, INITIAL, JoystickConfig, JoystickState
from tests.conftest import client_config, free_port


def record(kind: int, number: int, value: int, t_ms: int = 0) -> bytes:
    return EVENT.pack(t_ms, value, kind, number)


def state_with(*records: bytes, deadman: int = -1) -> JoystickState:
    state = JoystickState(JoystickConfig(deadman_button=deadman))
    for r in records:
        state.apply(r)
    return state


def test_centred_sticks_and_the_dead_zone_give_no_motion() -> None:
    initial = [record(AXIS | INITIAL, k, 0) for k in range(4)]
    assert state_with(*initial).command().is_zero()
    small = int(0.09 * 32767)  # 9 % of full scale is 72 mm/s, inside the 80 mm/s dead zone
    assert state_with(*initial, record(AXIS, 1, -small), record(AXIS, 0, small)).command() \
        .is_zero()


def test_full_deflection_gives_the_original_maxima_with_rep103_signs() -> None:
    forward = state_with(record(AXIS, 1, -32767)).command()      # stick pushed forward
    assert forward.vx == pytest.approx(0.8) and forward.vy == 0.0 and forward.wz == 0.0
    right = state_with(record(AXIS, 0, 32767)).command()         # stick pushed right
    assert right.vy == pytest.approx(-0.8)                        # REP-103: right is -y
    turn_right = state_with(record(AXIS, 3, 32767)).command()
    assert turn_right.wz == pytest.approx(-2.0)                   # clockwise


def test_the_dead_man_button_gates_commands() -> None:
    push = record(AXIS, 1, -32767)
    assert state_with(push, deadman=4).command().is_zero()
    assert state_with(push, record(BUTTON, 4, 1), deadman=4).command().vx == pytest.approx(0.8)
    assert state_with(push, record(BUTTON, 4, 1), record(BUTTON, 4, 0), deadman=4).command() \
        .is_zero()


@pytest.mark.integration
def test_the_service_on_a_fifo_publishes_while_deflected_and_survives_a_vanished_device(
        services, tmp_path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    fifo = tmp_path / "js0"
    os.mkfifo(fifo)
    services("router", "--listen", endpoint)
    services("joystick", "--connect", endpoint, "--device", str(fifo))
    got: list[tuple[float, dict]] = []
    lock = threading.Lock()

    def on_cmd(sample: zenoh.Sample) -> None:
        with lock:
            got.append((time.monotonic(), msgpack.unpackb(sample.payload.to_bytes())))

    def count() -> int:
        with lock:
            return len(got)

    with zenoh.open(client_config(endpoint)) as session:
        sub = session.declare_subscriber("robot/r0/cmd/teleop", on_cmd)
        time.sleep(1.5)
        before = 0
        for _ in range(2):  # the second time, after the device vanished and came back
            with open(fifo, "wb", buffering=0) as dev:
                dev.write(b"".join(record(AXIS | INITIAL, k, 0) for k in range(4)))
                time.sleep(0.6)
                assert count() == before  # centred: nothing sent
                dev.write(record(AXIS, 1, -32767))
                time.sleep(1.0)
                with lock:
                    sent = [d for _, d in got[before:]]
                assert 7 <= len(sent) <= 13  # 10 Hz
                assert all(d["vx"] == pytest.approx(0.8) for d in sent)
                dev.write(record(AXIS, 1, 0))
                time.sleep(0.5)
                with lock:
                    assert got[-1][1]["vx"] == 0.0  # one zero on release, then silence
                before = count()
                time.sleep(0.5)
                assert count() == before
            time.sleep(1.0)  # the writer closed: the device is gone
            assert count() == before
        sub.undeclare()


@given(st.lists(st.binary(min_size=8, max_size=8), max_size=60))
def test_any_event_records_give_a_command_within_the_originals_maxima(records) -> None:
    state = JoystickState(JoystickConfig(deadman_button=-1))
    for r in records:  # whatever a device (or a FIFO's writer) sends
        state.apply(r)
    cmd = state.command()
    assert abs(cmd.vx) <= 0.8 and abs(cmd.vy) <= 0.8 and abs(cmd.wz) <= 2.0
    assert all(math.isfinite(v) for v in (cmd.vx, cmd.vy, cmd.wz))
