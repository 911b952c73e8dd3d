"""Hostile input on every listening surface at once, from outside clients: nothing falls over.

A short run of ``bench/fuzz_bus.py`` (only zenoh and msgpack), ``bench/fuzz_ros2.py`` (on
the ROS 2 bridge's ``/cmd_vel``) and ``bench/fuzz_web.py`` against one live stack holding
every service that listens: the router, sim, LiDAR, camera, localiser, door controller
and crossing evaluator (the doors task), the coverage and accuracy evaluators, the
viewer, the Foxglove bridge, the recorder, the ROS 2 bridge, and the joystick bridge on
a FIFO fed random event records.
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import threading
import time

import pytest

from tests.conftest import ROOT, client_config, free_port, live_results

pytestmark = pytest.mark.integration
LISTENERS = {"sim", "lidar", "camera", "localiser", "controller", "crossing", "viewer",
             "coverage", "accuracy", "foxglove", "record", "ros2"}  # the joystick: robot js


def feed_fifo(path, stop: threading.Event) -> int:
    """Random 8-byte event records into the joystick's FIFO until ``stop``; how many."""
    rng, sent = random.Random(7), 0
    with open(path, "wb", buffering=0) as fifo:
        while not stop.wait(0.001):
            fifo.write(bytes(rng.getrandbits(8) for _ in range(8 * 16)))
            sent += 16
    return sent


def wait_alive(endpoint: str, names: set[str], timeout_s: float = 60.0) -> None:
    """Until every service in ``names`` has its liveliness token on the bus."""
    import zenoh

    deadline = time.monotonic() + timeout_s
    with zenoh.open(client_config(endpoint)) as session:
        while True:
            seen = {str(r.ok.key_expr).rsplit("/", 1)[1] for r in session.liveliness().get(
                "zencomp/alive/r0/*", timeout=2.0) if r.ok}
            if names <= seen:
                return
            assert time.monotonic() < deadline, f"never alive: {sorted(names - seen)}"
            time.sleep(0.2)


def bench(script: str, *args: str) -> dict:
    run = subprocess.run([sys.executable, "-I", str(ROOT / "bench" / script), *args],
                         cwd="/", capture_output=True, text=True, timeout=300)
    report = json.loads(run.stdout)
    assert run.returncode == 0 and report["survived"], run.stdout[-4000:] + run.stderr[-2000:]
    return report


def test_every_listening_surface_survives_hostile_input_and_the_trial_stays_valid(
        tmp_path, zencomp_up, services) -> None:
    viewer_port, fox_port = free_port(), free_port()
    up = zencomp_up("--world", "two_rooms", "--behaviour", "doors", "--localiser",
                    "--viewer-port", str(viewer_port), "--results", str(tmp_path / "doors"),
                    "--record", str(tmp_path / "fuzzed.mcap"), "--ros2",
                    "--open")  # the bus fuzz reaches every service only on an open bus
    common = ("--connect", up.endpoint, "--world", "two_rooms")
    services("evaluator", "--task", "coverage", *common,
             "--out", str(tmp_path / "coverage"), "--duration", "600")
    services("evaluator", "--task", "localise-static", *common,
             "--out", str(tmp_path / "accuracy"), "--duration", "600")
    fox = services("foxglove", *common, "--port", str(fox_port))
    fifo = tmp_path / "js0"
    os.mkfifo(fifo)
    # on a robot of its own: random records are real stick motions, and must not drive r0
    joystick = services("joystick", "--connect", up.endpoint, "--device", str(fifo),
                        "--robot", "js")
    stop = threading.Event()
    feeder = threading.Thread(target=feed_fifo, args=(fifo, stop), daemon=True)
    feeder.start()
    try:
        wait_alive(up.endpoint, LISTENERS)  # everything up
        time.sleep(2.0)  # the door trial running
        web = threading.Thread(target=lambda: results.append(bench(
            "fuzz_web.py", "--viewer", f"127.0.0.1:{viewer_port}", "--foxglove",
            f"127.0.0.1:{fox_port}", "--messages", "1500", "--churn", "100", "--http", "60")))
        results: list[dict] = []
        ros: list[dict] = []
        ros2 = threading.Thread(target=lambda: ros.append(bench(
            "fuzz_ros2.py", "--connect", up.endpoint, "--per-kind", "300", "--rate", "2000",
            "--others-drive")))  # the viewer's page fuzz drives too
        web.start()
        ros2.start()
        bus = bench("fuzz_bus.py", "--connect", up.endpoint, "--per-key", "400",
                    "--size-every", "200", "--rate", "8000", "--after-s", "4")
        web.join(timeout=300)
        ros2.join(timeout=300)
    finally:
        stop.set()
    assert results and results[0]["viewer"]["answers_after"] == 200
    assert results[0]["server_errors"] == 0 and results[0]["foxglove"]["http"], results[0]
    # thousands of bad requests and client messages: a bounded log, no traceback anywhere
    for name, text in (("foxglove", fox.output()), ("zencomp up", up.output())):
        assert "Traceback" not in text, f"{name}:\n{text[-3000:]}"
    assert len(fox.output().splitlines()) < 100, fox.output()[-3000:]
    assert ros and ros[0]["sent"] == 3600 and ros[0]["bridge_counts"]["malformed"] >= 3600
    assert set(bus["alive_before"]) >= LISTENERS, bus["alive_before"]
    assert bus["alive_after"] == bus["alive_before"] and not bus["tokens_lost_during"]
    assert bus["errors"] == 0
    assert min(bus["rate_after"].values()) >= 0.8, bus["rate_after"]
    counts = bus["service_counts"]
    for service in ("sim", "lidar", "camera", "localiser", "controller", "crossing",
                    "coverage", "accuracy", "foxglove", "record", "ros2"):
        assert counts[service]["malformed"] > 0, (service, counts[service])
        assert counts[service]["restarts"] == 0, (service, counts[service])
    assert counts["viewer"]["received"] > 0 and up.proc.poll() is None
    assert joystick.alive()
    up.close()  # the door trial ends here: written, and not cut by anything it was sent
    (_, doors), = live_results(tmp_path / "doors", "crossing")
    assert doors.get("valid") is not False and doors["invalid_before"] == 0, doors
    assert doors["foreign_poses"] > 0
