"""The bus helper over real Zenoh sessions on loopback: options, typed pub/sub, bad input."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time

import pytest

from shared import keys
from shared import messages as m
from shared.bus import (
    Bus,
    Inbox,
    ZenohOptions,
    add_zenoh_args,
    open_session,
    options_from_args,
)
from tests.conftest import free_port


def parse(argv: list[str]) -> ZenohOptions:
    parser = argparse.ArgumentParser()
    add_zenoh_args(parser)
    return options_from_args(parser.parse_args(argv))


def test_options_from_flags_and_environment(monkeypatch) -> None:
    monkeypatch.delenv("ZENOH_CONNECT", raising=False)
    monkeypatch.delenv("ZENOH_MODE", raising=False)
    assert parse([]).connect == (keys.DEFAULT_ROUTER_ENDPOINT,)
    assert parse(["--connect", "tcp/a:1,tcp/b:2", "--connect", "tcp/c:3"]).connect == \
        ("tcp/a:1", "tcp/b:2", "tcp/c:3")
    monkeypatch.setenv("ZENOH_CONNECT", "tcp/router:7447")
    monkeypatch.setenv("ZENOH_MODE", "peer")
    opts = parse([])
    assert opts.connect == ("tcp/router:7447",) and opts.mode == "peer"
    assert parse(["--connect", "tcp/x:1"]).connect == ("tcp/x:1",)  # flags beat env
    with pytest.raises(ValueError, match="does not exist"):
        parse(["--zenoh-config", "/nonexistent.json5"])


def test_config_file_is_applied_then_flags_on_top(tmp_path) -> None:
    conf = tmp_path / "z.json5"
    conf.write_text('{ mode: "peer", scouting: { multicast: { enabled: true } } }')
    opts = ZenohOptions(mode="peer", connect=(), config_file=conf)
    assert '"enabled":false' in opts.to_config().get_json("scouting/multicast").replace(" ", "")


@pytest.fixture
def pair():
    port = free_port()
    listen = ZenohOptions(mode="peer", connect=(), listen=(f"tcp/127.0.0.1:{port}",))
    dial = ZenohOptions(mode="peer", connect=(f"tcp/127.0.0.1:{port}",))
    with open_session(listen) as a, open_session(dial) as b:
        deadline = time.monotonic() + 10
        while b.zid() not in a.info.peers_zid():  # the two have met
            assert time.monotonic() < deadline, "the peers never connected"
            time.sleep(0.01)
        yield Bus(a, "r9"), Bus(b, "r9")


def until_subscribed(pub: Bus, topic) -> None:
    """Until ``pub``'s session knows a subscriber on ``topic`` (so nothing sent is lost)."""
    probe = pub.session.declare_publisher(pub.key(topic))
    deadline = time.monotonic() + 10
    while not probe.matching_status.matching:
        assert time.monotonic() < deadline, f"no subscriber on {pub.key(topic)} seen"
        time.sleep(0.01)
    probe.undeclare()


def until(condition, what: str, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, what
        time.sleep(0.01)


def test_typed_publish_and_receive(pair) -> None:
    pub, sub = pair
    inbox = sub.inbox(keys.CMD_AUTO, latest=False)
    until_subscribed(pub, keys.CMD_AUTO)
    sent = [m.VelocityCommand(t=i * 0.1, vx=0.1 * i, vy=0.0, wz=0.0) for i in range(20)]
    for msg in sent:
        pub.publish(keys.CMD_AUTO, msg)
    got = []
    deadline = time.monotonic() + 5
    while len(got) < 20 and time.monotonic() < deadline:
        msg = inbox.recv(0.5)
        if msg:
            got.append(msg)
    # the bus numbers each key's messages itself
    assert got == [dataclasses.replace(msg, seq=i) for i, msg in enumerate(sent)]
    assert pub.published == 20
    with pytest.raises(TypeError, match="carries VelocityCommand"):
        pub.publish(keys.CMD_AUTO, m.Clock(t=0.0, speed=1.0))


def test_an_inbox_that_falls_behind_says_so(pair, caplog) -> None:
    """The callback counts each sample pushed out of a full queue; the loop's next poll
    warns once, on the inbox module's logger, with the count and the queue's size."""
    pub, sub = pair
    inbox = Inbox(sub.session, sub.key(keys.POSE), m.Pose, latest=False, capacity=5)
    until_subscribed(pub, keys.POSE)
    for i in range(50):
        pub.publish(keys.POSE, m.Pose(t=float(i), x=0, y=0, yaw=0, vx=0, vy=0, wz=0))
    until(lambda: inbox.received == 50, f"{inbox.received} of 50 received")
    assert inbox.overflowed == 45
    with caplog.at_level(logging.WARNING, logger="shared.bus.inbox"):
        kept = [msg.t for msg in inbox.drain()]
    assert kept == [45.0, 46.0, 47.0, 48.0, 49.0]  # the oldest were dropped
    warned = [(r.name, r.levelno, r.getMessage()) for r in caplog.records]
    assert warned == [("shared.bus.inbox", logging.WARNING, "robot/r9/sim/pose: this loop "
                       "falls behind; 45 samples dropped so far (queue of 5)")]


def test_latest_inbox_keeps_only_the_newest(pair) -> None:
    pub, sub = pair
    inbox = sub.inbox(keys.POSE, latest=True)
    until_subscribed(pub, keys.POSE)
    for i in range(50):
        pub.publish(keys.POSE, m.Pose(t=float(i), x=0, y=0, yaw=0, vx=0, vy=0, wz=0))
    until(lambda: inbox.received == 50, f"{inbox.received} of 50 received")
    newest = inbox.poll()
    assert newest is not None and newest.t == 49.0
    assert inbox.poll() is None


def test_malformed_samples_are_counted_and_dropped(pair) -> None:
    pub, sub = pair
    inbox = sub.inbox(keys.CMD_TELEOP, latest=False)
    until_subscribed(pub, keys.CMD_TELEOP)
    key = pub.key(keys.CMD_TELEOP)
    pub.session.put(key, b"\x00\x01 not msgpack")
    pub.session.put(key, b"\x81\xa1x\x01")  # {"x": 1}
    good = m.VelocityCommand(t=1.0, vx=0.2, vy=0.0, wz=0.0)
    pub.publish(keys.CMD_TELEOP, good)
    assert inbox.recv(3.0) == good
    assert inbox.malformed == 2 and inbox.received == 3
