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
import warnings
from pathlib import Path

import msgpack
import pytest
import zenoh
from websockets.sync.client import connect

from services.trials.campaign import CampaignSpec, run_campaign
from services.trials.lockstep import deterministic_part
from tests.conftest import client_config, free_port
from tests.dockerstack import Stack, build_image, engine_available, image_size_mb

# the first one may wait for CI's image build (30 min at most, .ci/run): beyond pytest's 600 s
pytestmark = [pytest.mark.docker, pytest.mark.timeout(2400)]

if not engine_available():
    if os.environ.get("ZENCOMP_REQUIRE_DOCKER") == "1":
        raise RuntimeError("ZENCOMP_REQUIRE_DOCKER=1 but no Docker engine with compose answers")
    pytest.skip("no Docker engine with compose here (set ZENCOMP_REQUIRE_DOCKER=1 to fail)",
                allow_module_level=True)


@pytest.fixture(scope="module")
def image() -> str:
    return build_image()


def test_the_image_is_no_larger_than_documented(image) -> None:
    size = image_size_mb(image)
    assert size <= 500.0, f"the image is {size:.0f} MB; docs/performance.md says 497 (target 500)"
    assert size >= 400.0, f"the image is {size:.0f} MB: update the figure in docs/performance.md"
    # the offline build leaves no untagged build stage behind (1.3 GB each time otherwise)
    left = subprocess.run(["docker", "images", "-q", "-f", "dangling=true", "-f",
                           "label=zencomp.stage=build"], capture_output=True, text=True,
                          check=True).stdout.split()
    assert not left, f"untagged build-stage images left: {left}"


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


def wait_moving(listen: Listener, timeout_s: float) -> None:
    """Until the newest pose is a moving one (the sweep pauses only between states)."""
    deadline = time.monotonic() + timeout_s
    while not moving(listen.of("sim/pose")[-1][1]) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert moving(listen.of("sim/pose")[-1][1]), "the robot never moved"


def cut_trials(results: Path) -> list[dict]:
    """The live trials under ``results`` written as invalid (each in a folder of its own)."""
    found = [json.loads(p.read_text()) for p in results.rglob("coverage.json")
             if "latest" not in p.parts]
    return [r for r in found if r.get("valid") is False]


def health_status(stack: Stack, service: str) -> str:
    cid = stack.run("ps", "-q", service).stdout.strip()
    return subprocess.run(["docker", "inspect", "--format", "{{.State.Health.Status}}", cid],
                          check=True, capture_output=True, text=True).stdout.strip()


def test_compose_stack_serves_the_host_and_survives_a_controller_kill(image, tmp_path) -> None:
    port = free_port()
    # no results folder: Docker makes it for the mount, as on a fresh clone
    stack = Stack(f"zc{port}", port, tmp_path / "results", make_results=False,
                  ZENCOMP_WORLD="box1", ZENCOMP_PRESET="final")
    try:
        stack.run("--profile", "localiser", "up", "-d")
        with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as session:
            listen = Listener(session)
            for leaf in ("lidar/scan", "sim/pose", "coverage/stats", "localiser/pose"):
                listen.wait(leaf, 90)

            container = stack.run("ps", "-q", "controller").stdout.strip()
            wait_moving(listen, 30)
            subprocess.run(["docker", "kill", container], check=True, capture_output=True)
            t_kill = time.monotonic()  # the controller is dead once docker kill returns
            before = listen.of("sim/pose", since=t_kill - 0.5)
            time.sleep(2.0)
            after = listen.of("sim/pose", since=t_kill)
            assert after, "the sim stopped publishing when the controller died"
            assert moving(before[0][1]), "the robot was standing when the controller died"
            # the auto timeout (0.25 s) plus the brake (up to 0.19 s from top speed) would end
            # near 0.44 s; standing before 0.35 s is the controller's token vanishing (braking
            # at once from top speed ends near 0.19 s plus the token's travel; 0.24 s seen)
            still = [t - t_kill for t, p in after if moving(p)]
            assert not still or max(still) < 0.35, f"moving {max(still):.2f} s after the kill"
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
        kill_the_sim_inside_its_container(stack, port, tmp_path / "results")
    finally:
        ids = stack.run("ps", "-q", "-a", check=False).stdout.split()
        stack.run("stop", "-t", "30", check=False)
        infos = [json.loads(subprocess.run(["docker", "inspect", cid], capture_output=True,
                                           text=True).stdout or "[{}]")[0] for cid in ids]
        ended = {i["Name"]: (i["State"]["ExitCode"], stack.run(
            "logs", "--tail", "40", i["Config"]["Labels"]["com.docker.compose.service"],
            check=False).stdout[-4000:]) for i in infos if i.get("State", {}).get("ExitCode")}
        stack.run("down", "-v", check=False)
        left = stack.run("ps", "-q", "-a", check=False).stdout.split()
    # every service stopped by itself on SIGTERM: none was left for Docker to SIGKILL (137);
    # one its own shutdown limit ended (exit 1) is a hang worth seeing, with its stacks
    states = {i.get("Name"): i.get("State", {}).get("Status") for i in infos}
    assert states and set(states.values()) == {"exited"}, states
    assert left == [], f"containers left after compose down: {left}"
    assert {name for name, (code, _) in ended.items() if code == 137} == set(), ended
    for name, (code, logs) in ended.items():
        warnings.warn(f"{name} ended with exit {code}:\n{logs}", stacklevel=1)


# run inside the sim's container: SIGKILL its Python process (not this one, not the init)
KILL_SIM = ("import os; [os.kill(int(p), 9) for p in os.listdir('/proc') if p.isdigit() and "
            "int(p) not in (1, os.getpid()) and b'services.sim' in "
            "open(f'/proc/{p}/cmdline', 'rb').read()]")


def kill_the_sim_inside_its_container(stack: Stack, port: int, results) -> None:
    """Compose restarts the sim; the evaluator writes the cut trial as invalid, then goes on."""
    with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as session:
        listen = Listener(session)
        listen.wait("coverage/stats", 30)
        runs = {p["run"] for _, p in listen.of("sim/pose")}
        sim = stack.run("ps", "-q", "sim").stdout.strip()
        # the exec may itself be killed (137) when the container stops with its main process
        killer = subprocess.run(["docker", "exec", sim, "python", "-c", KILL_SIM],
                                capture_output=True, text=True)
        assert killer.returncode in (0, 137), killer.stderr
        t_kill = time.monotonic()
        deadline = t_kill + 60
        while time.monotonic() < deadline and not cut_trials(results):
            time.sleep(0.2)
        invalid = cut_trials(results)
        assert len(invalid) == 1, "no invalid trial written after the sim restarted"
        cut = invalid[0]
        assert cut["valid"] is False and "the simulator restarted" in cut["invalid_reason"]
        assert results.stat().st_uid == 10001  # handed to the services' user by compose
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not listen.of("coverage/stats", since=t_kill + 1.0):
            time.sleep(0.2)
        fresh = listen.of("coverage/stats", since=t_kill + 1.0)
        assert fresh, "coverage/stats stopped after the sim restarted"
        new_runs = {p["run"] for _, p in listen.of("sim/pose", since=t_kill + 1.0)}
        assert new_runs and not new_runs & runs, "the restarted sim kept its run identity"
        # the new trial starts over, and the jump back to the start is no stripe: its
        # distance is what the base can drive in its time (1.5 m/s at most)
        last = fresh[-1][1]
        assert last["elapsed"] < time.monotonic() - t_kill + 1.0
        assert last["distance_m"] <= 1.5 * last["elapsed"] + 0.1, last
        listen.sub.undeclare()


def test_the_cluster_profile_runs_a_campaign_that_survives_a_killed_worker(
        image, tmp_path) -> None:
    """A Dask scheduler and two worker containers; a campaign submitted from this host,
    one worker killed while it runs a trial: every trial once, equal to a local campaign."""
    port, scheduler = free_port(), free_port()
    stack = Stack(f"zc{port}", port, tmp_path / "unused", ZENCOMP_SCHEDULER_PORT=str(scheduler),
                  ZENCOMP_DASHBOARD_PORT=str(free_port()))
    spec = CampaignSpec(worlds=("simple", "box1"), trials=3, seed=3, duration_s=30.0)
    out, done = tmp_path / "cluster", {}
    try:
        stack.run("--profile", "cluster", "up", "-d", "--scale", "worker=2", "scheduler",
                  "worker", timeout_s=300)
        address = f"tcp://127.0.0.1:{scheduler}"
        campaign = threading.Thread(target=lambda: done.update(results=run_campaign(
            spec, out, cluster=address, stream=io.StringIO())))
        campaign.start()
        journal = out / "trials.jsonl"
        deadline = time.monotonic() + 240
        while not (journal.exists() and journal.read_text().count("\n") >= 1):
            assert time.monotonic() < deadline and campaign.is_alive(), "no trial finished"
            time.sleep(0.1)
        workers = stack.run("ps", "-q", "worker").stdout.split()
        assert len(workers) == 2
        subprocess.run(["docker", "kill", workers[0]], check=True, capture_output=True)
        campaign.join(timeout=400)
        assert not campaign.is_alive()
    finally:
        stack.run("--profile", "cluster", "down", "-v", "-t", "3", check=False)
    recorded = [json.loads(x) for x in (out / "trials.jsonl").read_text().splitlines()]
    assert len({r["trial_id"] for r in recorded}) == len(recorded) == 6
    local = run_campaign(spec, tmp_path / "local", workers=2, stream=io.StringIO())
    assert {r["trial_id"]: deterministic_part(r) for r in recorded} == \
        {r["trial_id"]: deterministic_part(json.loads(json.dumps(r))) for r in local}
    assert len(list((out / "maps").glob("*.png"))) == 6 and (out / "summary.md").exists()


def test_the_default_stack_logs_every_service_in_and_lets_anyone_drive_only(
        image, tmp_path) -> None:
    """Compose's secured bus: the services log in as their roles with this run's passwords;
    an anonymous host client watches everything and drives, and its forged pose and tokens
    never reach the stack."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    stack = Stack(f"zc{port}", port, tmp_path / "results", ZENCOMP_HEALTH_INTERVAL="2s")
    try:
        stack.run("--profile", "ros2", "up", "-d", "router", "sim", "lidar", "ros2")
        with zenoh.open(client_config(endpoint, timeout_ms=60000)) as session:
            scans: list[bytes] = []  # the ROS 2 bridge, logged in as ros2, may put its topics
            ros = session.declare_subscriber("0/scan/**", lambda s: scans.append(
                s.payload.to_bytes()))
            listen = Listener(session)
            for leaf in ("lidar/scan", "sim/pose"):  # both logged in with their own users
                listen.wait(leaf, 90)
            deadline = time.monotonic() + 60
            while not scans and time.monotonic() < deadline:
                time.sleep(0.1)
            ros.undeclare()
            assert scans and scans[-1][:4] == b"\x00\x01\x00\x00"
            deadline = time.monotonic() + 60  # Docker's own health check, on the token
            while health_status(stack, "lidar") != "healthy" and time.monotonic() < deadline:
                time.sleep(0.5)
            assert health_status(stack, "lidar") == "healthy"
            with zenoh.open(client_config(endpoint)) as forger:  # another anonymous one
                forged = [forger.liveliness().declare_token(f"zencomp/{t}/r0/camera")
                          for t in ("alive", "given-up")]
                forger.put("robot/r0/sim/pose", msgpack.packb(  # a fake pose: refused
                    {"v": 1, "t": 0.0, "seq": 0, "x": 9.0, "y": 9.0, "yaw": 0.0, "vx": 0.0,
                     "vy": 0.0, "wz": 0.0}))
                t0 = time.monotonic()
                for seq in range(15):  # anyone may drive
                    forger.put("robot/r0/cmd/teleop", msgpack.packb(
                        {"v": 1, "t": 0.0, "seq": seq, "vx": 0.0, "vy": 0.0, "wz": 1.0}))
                    time.sleep(0.1)
                assert any(moving(p) for _, p in listen.of("sim/pose", since=t0))
                # neither the stack nor another anonymous client saw the forgery
                assert all(p["x"] != 9.0 for _, p in listen.of("sim/pose"))
                assert not [r for r in session.liveliness().get("zencomp/**/camera", timeout=2.0)
                            if r.ok is not None]
                lidar = stack.run("ps", "-q", "lidar").stdout.strip()
                for service in ("camera", "nosuch"):  # seen from the stack: no such service
                    assert subprocess.run(["docker", "exec", lidar, "zencomp", "health",
                                           "--service", service], capture_output=True
                                          ).returncode == 1, service
                assert subprocess.run(["docker", "exec", lidar, "zencomp", "health", "--service",
                                       "sim"], capture_output=True).returncode == 0
                for token in forged:
                    token.undeclare()
            listen.sub.undeclare()
        # a trusted client of the user's own: a container of the stack with a role's file
        trusted = stack.run("run", "--rm", "--no-deps", "-e",
                            "ZENOH_CONFIG=/run/zencomp/trials.json5", "sim", "zencomp",
                            "health", "--service", "lidar", check=False)
        assert trusted.returncode == 0, trusted.stdout + trusted.stderr
    finally:
        stack.run("down", "-v", "-t", "3", check=False)


def test_the_doors_profile_runs_the_door_task_with_its_camera_and_evaluator(image,
                                                                             tmp_path) -> None:
    """ZENCOMP_TASK picks the controller and the evaluator; the profile adds the camera.
    The ros2 profile beside it puts the robot on rmw_zenoh's keys, in the domain and
    namespace the environment gives. On the open profile anyone may put anything."""
    port = free_port()
    stack = Stack(f"zd{port}", port, tmp_path / "results", ZENCOMP_WORLD="two_rooms",
                  ZENCOMP_TASK="doors", ROS_DOMAIN_ID="3", ZENCOMP_ROS_NAMESPACE="/robot1",
                  ZENCOMP_ZENOH_PROFILE="open")
    try:
        stack.run("--profile", "doors", "--profile", "ros2", "up", "-d")
        with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as session:
            images: list[tuple[bytes, bytes]] = []
            ros = session.declare_subscriber(
                "3/robot1/camera/image/compressed/sensor_msgs::msg::dds_::CompressedImage_/*",
                lambda s: images.append((s.payload.to_bytes(), s.attachment.to_bytes()
                                         if s.attachment is not None else b"")))
            listen = Listener(session)
            for leaf in ("camera/image", "controller/markers", "crossing/status"):
                listen.wait(leaf, 90)
            states = {d["state"] for _, d in listen.of("controller/state")}
            assert states and not states & {"SPIRAL", "TURN", "FORWARD", "FOLLOW_WALL"}, states
            deadline = time.monotonic() + 60
            while not images and time.monotonic() < deadline:
                time.sleep(0.1)
            ros.undeclare()
            data, att = images[-1]
            assert data[:4] == b"\x00\x01\x00\x00" and b"jpeg" in data and len(att) == 33
            nodes = [str(r.ok.key_expr) for r in session.liveliness().get(
                "@ros2_lv/3/*/*/*/NN/**", timeout=3.0) if r.ok]
            assert len(nodes) == 1 and nodes[0].endswith("/%robot1/zencomp_r0"), nodes
            with zenoh.open(client_config(f"tcp/127.0.0.1:{port}")) as other:
                other.put("robot/r0/controller/state", msgpack.packb({"state": "FORGED"}))
                deadline = time.monotonic() + 10
                while not any(d.get("state") == "FORGED" for _, d in
                              listen.of("controller/state")) and time.monotonic() < deadline:
                    time.sleep(0.1)
            assert any(d.get("state") == "FORGED" for _, d in listen.of("controller/state"))
        assert "evaluator" in stack.run("ps", "--services").stdout.split()
    finally:
        stack.run("down", "-v", "-t", "3", check=False)
