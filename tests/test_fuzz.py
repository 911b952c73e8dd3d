"""Malformed payloads at volume, from a separate zenoh + msgpack process: nothing falls over."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from tests.conftest import ROOT, free_port

pytestmark = pytest.mark.integration


def test_every_service_survives_a_flood_of_malformed_payloads(tmp_path) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    up = subprocess.Popen([sys.executable, "-m", "services", "up", "--world", "box1",
                           "--localiser", "--viewer-port", str(free_port()), "--zenoh-listen",
                           endpoint, "--results", str(tmp_path)], cwd=ROOT,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          start_new_session=True)
    try:
        time.sleep(8.0)  # everything up and sweeping
        fuzz = subprocess.run([sys.executable, "-I", str(ROOT / "bench" / "fuzz_bus.py"),
                               "--connect", endpoint, "--per-key", "600",
                               "--oversized-every", "300"], cwd="/", capture_output=True,
                              text=True, timeout=180)
        report = json.loads(fuzz.stdout)
        assert fuzz.returncode == 0 and report["survived"], fuzz.stdout + fuzz.stderr
        assert set(report["alive_before"]) >= {"sim", "lidar", "controller", "coverage",
                                               "localiser", "viewer"}
        assert report["alive_after"] == report["alive_before"]
        assert report["sent"] == 15 * 600
        for service in ("sim", "lidar", "controller", "coverage", "localiser"):
            counts = report["service_counts"][service]
            assert counts["malformed"] > 0 and counts["oversized"] > 0, (service, counts)
        assert up.poll() is None, "zencomp up stopped"
    finally:
        os.killpg(up.pid, signal.SIGTERM)
        out, _ = up.communicate(timeout=30)
    assert "Traceback" not in out and "crashed" not in out
