"""Malformed payloads at volume, from a separate zenoh + msgpack process: nothing falls over."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from tests.conftest import ROOT, free_port

pytestmark = pytest.mark.integration


def test_every_service_survives_a_flood_of_malformed_payloads(tmp_path, zencomp_up) -> None:
    up = zencomp_up("--world", "box1", "--localiser", "--viewer-port", str(free_port()),
                    "--results", str(tmp_path))
    endpoint = up.endpoint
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
        assert up.proc.poll() is None, "zencomp up stopped"
    finally:
        up.close()
    assert "Traceback" not in up.output() and "crashed" not in up.output()
