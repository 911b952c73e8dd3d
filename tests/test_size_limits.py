"""The 4 MiB payload limit, at its edge, on every receiver: the bus's inboxes, the recorder,
the viewer and the Foxglove bridge each take a payload of exactly 4 MiB and drop, unread
and counted, one of 4 MiB and one byte."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import msgpack
import pytest
import zenoh

from shared import keys
from shared import messages as m
from shared.bus.inbox import Inbox
from shared.wire import MAX_PAYLOAD_BYTES
from tests.conftest import ROOT, client_config, free_port

pytestmark = pytest.mark.integration
STATE = keys.CONTROLLER_STATE.key("r0")


def padded(size: int) -> bytes:
    """A valid ControllerState of exactly ``size`` bytes (an unknown field pads it)."""
    fields = m.ControllerState(t=1.0, state="EDGE", vx=0.0, vy=0.0, wz=0.0).to_dict()
    base = len(msgpack.packb({**fields, "pad": b""}, use_bin_type=True))
    for extra in range(size - base - 8, size - base + 1):  # the bin header grows with n
        out = msgpack.packb({**fields, "pad": b"\0" * extra}, use_bin_type=True)
        if len(out) == size:
            return out
    raise AssertionError(size)


def test_the_padding_makes_exact_sizes_of_a_valid_message() -> None:
    for size in (MAX_PAYLOAD_BYTES, MAX_PAYLOAD_BYTES + 1):
        payload = padded(size)
        assert len(payload) == size and m.ControllerState.from_bytes(payload).state == "EDGE"


def test_every_receiver_takes_4_mib_and_drops_one_byte_more(router, services, tmp_path) -> None:
    viewer_port, fox_port = free_port(), free_port()
    services("viewer", "--connect", router, "--port", str(viewer_port))
    services("foxglove", "--connect", router, "--port", str(fox_port))
    recording = tmp_path / "edge.mcap"
    recorder = services("__main__", "record", "--connect", router, "-o", str(recording))
    statuses: dict[str, m.ServiceStatus] = {}
    lock = threading.Lock()

    def keep(sample: zenoh.Sample) -> None:
        status = m.ServiceStatus.from_bytes(sample.payload.to_bytes())
        with lock:
            statuses[status.service] = status

    with zenoh.open(client_config(router)) as session:
        sub = session.declare_subscriber("robot/r0/*/status", keep)
        inbox = Inbox(session, STATE, m.ControllerState, latest=False)
        deadline = time.monotonic() + 30
        while not {"viewer", "foxglove", "record"} <= set(statuses):
            assert time.monotonic() < deadline, sorted(statuses)
            time.sleep(0.1)
        pub = session.declare_publisher(STATE)
        pub.put(padded(MAX_PAYLOAD_BYTES))
        pub.put(padded(MAX_PAYLOAD_BYTES + 1))
        deadline = time.monotonic() + 20
        while not all(s.oversized == 1 and s.received >= 1 for name, s in statuses.items()
                      if name in ("viewer", "foxglove", "record")):
            assert time.monotonic() < deadline, statuses
            time.sleep(0.1)
        got = inbox.recv(5.0)
        assert got is not None and got.state == "EDGE" and inbox.recv(0.5) is None
        assert inbox.oversized == 1 and inbox.malformed == 0
        inbox.close()
        sub.undeclare()
    with lock:
        for name in ("viewer", "foxglove", "record"):
            assert statuses[name].oversized == 1 and statuses[name].malformed == 0, name
    recorder.terminate()
    info = subprocess.run([sys.executable, "-m", "services", "info", str(recording), "--json"],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    counts = {key: row["count"] for key, row in json.loads(info.stdout)["keys"].items()}
    assert counts[STATE] == 1  # the 4 MiB one, once
