"""The zencomp command line: keys, up (embedded launcher) and echo, as real processes."""

from __future__ import annotations

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from shared import keys
from tests.conftest import ROOT, free_port

pytestmark = pytest.mark.integration


def zencomp(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "services", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)


def test_keys_lists_every_topic_with_units() -> None:
    out = subprocess.run([sys.executable, "-m", "services", "keys"], cwd=ROOT, text=True,
                         capture_output=True, check=True).stdout
    for topic in keys.TOPICS:
        assert topic.key("<id>") in out
    assert "rad/s" in out and "m/s" in out
    md = subprocess.run([sys.executable, "-m", "services", "keys", "--markdown"], cwd=ROOT,
                        text=True, capture_output=True, check=True).stdout
    assert md == keys.key_table_markdown()


def test_up_runs_everything_and_stops_by_itself_with_duration(zencomp_up) -> None:
    up = zencomp_up("--world", "box1", "--behaviour", "none", "--no-viewer", "--duration",
                    "3", "--speed", "2")
    echo = zencomp("echo", "robot/r0/lidar/scan", "--count", "2", "--connect", up.endpoint)
    echo_out, _ = echo.communicate(timeout=60)
    code = up.wait(90)
    out = up.output()
    assert code == 0, out
    for name in ("router", "sim", "lidar"):
        assert f"started {name}" in out
    assert "reached 3.0 s of sim time" in out
    assert out.rstrip().endswith("all services stopped")
    assert "did not stop in time" not in out
    lines = [ln for ln in echo_out.splitlines() if ln.startswith("robot/r0/lidar/scan:")]
    assert len(lines) == 2 and "points, float32 x y z" in lines[0]


def gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_up_stops_all_services_on_sigterm(zencomp_up) -> None:
    up = zencomp_up("--viewer-port", str(free_port()))
    echo = zencomp("echo", "robot/r0/sim/clock", "--count", "1", "--connect", up.endpoint)
    echo.communicate(timeout=60)  # everything is up once a clock tick arrives
    up.proc.send_signal(signal.SIGTERM)
    up.wait(60)  # how fast is not this test's: it only must not hang
    out = up.output()
    pids = {name: int(pid) for name, pid in re.findall(r"started (\S+)\s+pid (\d+)", out)}
    assert {"router", "sim", "lidar"} <= set(pids), out
    # each service's own session: none outlives ``up`` (after reaping, given time)
    deadline = time.monotonic() + 30
    while not all(gone(pid) for pid in pids.values()) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert [name for name, pid in pids.items() if not gone(pid)] == [], out
    assert "all services stopped" in out and "did not stop in time" not in out


def test_up_rejects_an_unknown_world_with_a_hint(zencomp_up) -> None:
    up = zencomp_up("--world", "box3", listen=False)
    assert up.wait(60) == 2
    assert "did you mean" in up.output()


def test_router_on_a_busy_port_fails_with_a_clear_error(services) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    first = services("router", "--listen", endpoint)
    deadline = time.monotonic() + 60  # until the first one holds the port
    while True:
        try:
            socket.create_connection(("127.0.0.1", int(endpoint.rsplit(":", 1)[1])), 1).close()
            break
        except OSError:
            assert time.monotonic() < deadline and first.alive(), first.output()
            time.sleep(0.1)
    second = subprocess.run([sys.executable, "-m", "services.router", "--listen", endpoint],
                            cwd=ROOT, text=True, capture_output=True, timeout=60)
    assert second.returncode == 2
    assert "cannot start the router" in second.stderr
    assert first.alive()


def run_cli(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "services", *args], cwd=kw.pop("cwd", ROOT),
                          text=True, capture_output=True, timeout=120, **kw)


@pytest.mark.parametrize(("args", "usage", "hint"), [
    (("up", "--behavior", "none"), "usage: zencomp up", "did you mean --behaviour?"),
    (("campaign", "--trails", "3"), "usage: zencomp campaign", "did you mean --trials?"),
    (("trial", "--world", "box1", "--sede", "3"), "usage: zencomp trial",
     "did you mean --seed?"),
    (("upp",), "usage: zencomp", "did you mean 'up'?"),
    (("up", "--behaviour", "swep"), "usage: zencomp up", "did you mean 'sweep'?"),
])
def test_a_misspelt_flag_gets_its_subcommand_s_usage_and_the_nearest_flag(args, usage,
                                                                         hint) -> None:
    done = run_cli(*args)
    assert done.returncode == 2
    assert usage in done.stderr and hint in done.stderr, done.stderr


def test_a_service_s_misspelt_flag_gets_the_nearest_one() -> None:
    done = subprocess.run([sys.executable, "-m", "services.lidar", "--wrold", "box1"], cwd=ROOT,
                          text=True, capture_output=True, timeout=120)
    assert done.returncode == 2 and "did you mean --world?" in done.stderr


def test_every_command_is_dispatched_to_its_module() -> None:
    from services.cli.main import parser
    sub = next(a for a in parser()._actions if a.dest == "command")
    assert {"up", "keys", "echo", "teleop", "doctor", "health", "new", "trial", "campaign",
            "worker", "world", "record", "replay", "info", "foxglove", "ros2"} == set(sub.choices)
    for name, command in sub.choices.items():
        assert callable(command.get_default("run")), f"{name} has no run function"


def test_a_trial_prints_no_pybullet_banner_and_its_starter_commands_work(tmp_path) -> None:
    trial = run_cli("trial", "--world", "simple", "--duration", "2", "--seed", "3")
    assert trial.returncode == 0, trial.stderr
    assert "pybullet build time" not in trial.stderr + trial.stdout
    new = run_cli("new", "controller", "bouncy", "--dir", str(tmp_path))
    assert new.returncode == 0, new.stderr
    lines = new.stdout.splitlines()
    score = next(ln for ln in lines if ln.startswith("score it: ")).removeprefix("score it: ")
    assert "pip install pytest" in next(ln for ln in lines if ln.startswith("test it:"))
    words = score.split()
    assert words[0] == "zencomp"
    scored = run_cli(*words[1:], "--duration", "2")
    assert scored.returncode == 0, scored.stderr
    result = json.loads(scored.stdout)
    assert result["task"] == "coverage" and "Bouncy" in result["preset"] + str(result)


def test_a_bad_setting_in_the_environment_fails_only_the_command_that_reads_it() -> None:
    env = {**os.environ, "ZENCOMP_SEED": "x", "ZENCOMP_SPEED": "fast"}
    listing = subprocess.run([sys.executable, "-m", "services", "keys"], cwd=ROOT, env=env,
                             capture_output=True, text=True, timeout=60)
    assert listing.returncode == 0 and "Traceback" not in listing.stderr
    up = subprocess.run([sys.executable, "-m", "services", "up", "--duration", "1"], cwd=ROOT,
                        env=env, capture_output=True, text=True, timeout=60)
    assert up.returncode == 2 and "Traceback" not in up.stderr
    assert "invalid" in up.stderr and ("--seed" in up.stderr or "--speed" in up.stderr)
