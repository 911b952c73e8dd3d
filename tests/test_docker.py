"""End to end with a real Docker engine: the compose stack, a host subscriber, campaigns.

Skipped where no engine exists; ``ZENCOMP_REQUIRE_DOCKER=1`` (set by .ci/run) turns the
skip into a failure.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import threading
import time
import urllib.request

import msgpack
import pytest
import zenoh
from websockets.sync.client import connect

from services.trials.campaign import CampaignSpec, run_campaign
from services.trials.lockstep import deterministic_part
from tests.conftest import client_config, free_port
from tests.dockerstack import Stack, build_image, engine_available

pytestmark = pytest.mark.docker

if not engine_available():
    if os.environ.get("ZENCOMP_REQUIRE_DOCKER") == "1":
        raise RuntimeError("ZENCOMP_REQUIRE_DOCKER=1 but no Docker engine with compose answers")
    pytest.skip("no Docker engine with compose here (set ZENCOMP_REQUIRE_DOCKER=1 to fail)",
                allow_module_level=True)


@pytest.fixture(scope="module")
def image() -> str:
    return build_image()


class Listener:
    """Latest samples per key and the wall time each arrived, from a plain zenoh client."""

    def __init__(self, session: zenoh.Session) -> None:
        self.lock = threading.Lock()
        self.samples: list[tuple[float, str, dict]] = []
        self.sub = session.declare_subscriber("robot/r0/**", self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        data = msgpack.unpackb(sample.payload.to_bytes())
        with self.lock:
            self.samples.append((time.monotonic(), str(sample.key_expr), data))

    def of(self, leaf: str, since: float = 0.0) -> list[tuple[float, dict]]:
        with self.lock:
            return [(t, d) for t, k, d in self.samples if k.endswith(leaf) and t >= since]

    def wait(self, leaf: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self.of(leaf) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert self.of(leaf), f"no {leaf} within {timeout_s} s"


def moving(pose: dict) -> bool:
    return abs(pose["vx"]) + abs(pose["vy"]) + abs(pose["wz"]) > 1e-3


def test_compose_stack_serves_the_host_and_survives_a_controller_kill(image, tmp_path) -> None:
    port = free_port()
    stack = Stack(f"zc{port}", port, tmp_path / "results", ZENCOMP_WORLD="box1",
                  ZENCOMP_PRESET="final")
    try:
        stack.run("up", "-d")
        with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as session:
            listen = Listener(session)
            for leaf in ("lidar/scan", "sim/pose", "coverage/stats", "localiser/pose"):
                listen.wait(leaf, 90)
            deadline = time.monotonic() + 30
            while not moving(listen.of("sim/pose")[-1][1]) and time.monotonic() < deadline:
                time.sleep(0.1)
            assert moving(listen.of("sim/pose")[-1][1]), "the robot never moved"

            container = stack.run("ps", "-q", "controller").stdout.strip()
            subprocess.run(["docker", "kill", container], check=True, capture_output=True)
            t_kill = time.monotonic()  # the controller is dead once docker kill returns
            time.sleep(2.0)
            after = listen.of("sim/pose", since=t_kill)
            assert after, "the sim stopped publishing when the controller died"
            still = [t - t_kill for t, p in after if moving(p)]
            assert not still or max(still) < 0.5, f"moving {max(still):.2f} s after the kill"
            assert listen.of("lidar/scan", since=t_kill + 1.0), "lidar stopped too"

            t_start = time.monotonic()
            stack.run("start", "controller")
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not any(
                    moving(p) for _, p in listen.of("sim/pose", since=t_start)):
                time.sleep(0.2)
            assert any(moving(p) for _, p in listen.of("sim/pose", since=t_start))
            listen.sub.undeclare()
        page = f"http://127.0.0.1:{stack.viewer_port}/"
        with urllib.request.urlopen(page, timeout=10) as resp:
            assert b"zencomp viewer" in resp.read()
        with connect(page.replace("http", "ws") + "ws", max_size=2**22) as ws:
            frames = [json.loads(ws.recv(timeout=20)) for _ in range(3)]
        services = next(f for f in frames if f["type"] == "frame")["services"]
        assert {"sim", "lidar", "controller", "viewer"} <= set(services)
        for name in ("router", "sim", "viewer"):  # unprivileged, and published on loopback
            cid = stack.run("ps", "-q", name).stdout.strip()
            info = json.loads(subprocess.run(["docker", "inspect", cid], check=True,
                                             capture_output=True, text=True).stdout)[0]
            assert info["Config"]["User"] == "10001:10001", (name, info["Config"]["User"])
            for bindings in (info["HostConfig"]["PortBindings"] or {}).values():
                assert all(b["HostIp"] == "127.0.0.1" for b in bindings), (name, bindings)
    finally:
        t0 = time.monotonic()
        stack.run("down", "-t", "3", check=False)
        took = time.monotonic() - t0
    # under Docker's own 3 s kill: the services stopped by themselves on SIGTERM
    assert took < 3.0, f"compose down took {took:.1f} s"


def test_scaled_runners_match_a_local_campaign(image, tmp_path) -> None:
    port = free_port()
    results = tmp_path / "results"
    stack = Stack(f"zc{port}", port, results, ZENCOMP_CAMPAIGN="e2e",
                  ZENCOMP_CAMPAIGN_WORLDS="simple,box1", ZENCOMP_CAMPAIGN_TRIALS="3",
                  ZENCOMP_CAMPAIGN_SEED="3", ZENCOMP_DURATION="30")
    try:
        stack.run("--profile", "trials", "up", "--scale", "runner=2", "--exit-code-from",
                  "campaign", "router", "runner", "campaign", timeout_s=600)
    finally:
        stack.run("--profile", "trials", "down", "-t", "3", check=False)
    recorded = [json.loads(x) for x in (results / "e2e" / "trials.jsonl").read_text().splitlines()]
    assert len({r["trial_id"] for r in recorded}) == len(recorded) == 6
    local = run_campaign(CampaignSpec(worlds=("simple", "box1"), trials=3, seed=3,
                                      duration_s=30.0), tmp_path / "local", workers=2,
                         stream=io.StringIO())
    assert {r["trial_id"]: deterministic_part(r) for r in recorded} == \
        {r["trial_id"]: deterministic_part(json.loads(json.dumps(r))) for r in local}
    assert (results / "e2e" / "summary.md").exists()
