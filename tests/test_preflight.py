"""``zencomp up`` checks everything it can before it starts anything."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from services.up.preflight import endpoint_address, port_taken
from shared.config import ConfigError
from tests.conftest import ROOT, free_port, live_results


def up(*args: str, timeout_s: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "services", "up", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout_s)


def test_endpoints_parse_or_say_how_to_write_them() -> None:
    assert endpoint_address("tcp/127.0.0.1:7447") == ("tcp", "127.0.0.1", 7447)
    assert endpoint_address("tcp/[::1]:7447") == ("tcp", "::1", 7447)
    assert endpoint_address("udp/127.0.0.1:7447") == ("udp", "127.0.0.1", 7447)
    assert endpoint_address("unixsock-stream//tmp/z.sock") is None
    with pytest.raises(ConfigError, match="tcp/HOST:PORT"):
        endpoint_address("tcp/localhost")


def test_a_udp_endpoint_is_checked_with_a_udp_bind() -> None:
    """A UDP port in use is taken though TCP on the same number is free, and back."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        assert port_taken("127.0.0.1", port, "udp") is not None
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as tcp:
            try:
                tcp.bind(("127.0.0.1", port))
            except OSError:
                return  # the TCP number is taken too on this machine: nothing to compare
        assert port_taken("127.0.0.1", port, "tcp") is None


def test_a_broken_world_file_is_said_once_and_nothing_starts(tmp_path) -> None:
    world = tmp_path / "broken.toml"
    world.write_text("[room\nsize_m = [4, 4]\n")
    done = up("--world", str(world), "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}")
    assert done.returncode == 2
    assert done.stderr.count("not valid TOML") == 1 and str(world) in done.stderr
    assert "started" not in done.stdout and "viewer: open" not in done.stdout


def test_a_taken_viewer_port_and_a_missing_router_are_refused_before_starting() -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        done = up("--viewer-port", str(port), "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}")
    assert done.returncode == 2 and f"the viewer port 127.0.0.1:{port} is taken" in done.stderr
    assert "started" not in done.stdout
    done = up("--no-router", "--no-viewer", "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}")
    assert done.returncode == 2 and "no router answers" in done.stderr


@pytest.mark.integration
def test_a_second_up_beside_a_running_one_starts_nothing(zencomp_up, tmp_path) -> None:
    first = zencomp_up("--world", "simple", "--no-viewer", "--duration", "16", "--results",
                       str(tmp_path / "first"))
    deadline = time.monotonic() + 30
    while "started sim" not in first.output():
        assert time.monotonic() < deadline, first.output()
        time.sleep(0.1)
    time.sleep(3.0)
    port = first.endpoint.rsplit(":", 1)[1]
    second = up("--world", "simple", "--no-viewer", "--zenoh-listen",
                f"tcp/127.0.0.1:{port}", "--results", str(tmp_path / "first"))
    assert second.returncode == 2
    assert f"the router endpoint tcp/127.0.0.1:{port} is taken" in second.stderr
    assert "started" not in second.stdout
    # joining the first stack's router with the same robot id: refused, the fix named
    third = up("--world", "simple", "--no-viewer", "--no-router", "--zenoh-listen",
               f"tcp/127.0.0.1:{port}", "--results", str(tmp_path / "third"))
    assert third.returncode == 2 and "Traceback" not in third.stderr
    assert "robot 'r0' is already simulated on the bus" in third.stderr
    assert "another --robot" in third.stderr and "started" not in third.stdout
    assert first.wait(90) == 0
    assert len(live_results(tmp_path / "first")) == 1  # the first stack's one trial, whole
    assert "valid" not in live_results(tmp_path / "first")[0][1]


def test_a_results_folder_that_cannot_be_written_is_said_before_anything_starts(tmp_path):
    blocker = tmp_path / "results"
    blocker.write_text("a file where the results folder should be\n")
    done = up("--world", "simple", "--no-viewer", "--results", str(blocker / "live"))
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert f"the results folder {blocker / 'live'} cannot be written ({blocker} is a file" \
        in done.stderr
    assert "started" not in done.stdout


@pytest.mark.skipif(os.geteuid() != 0, reason="handing a folder to another user needs root")
def test_compose_s_start_step_hands_docker_s_fresh_results_folder_to_the_services(
        tmp_path) -> None:
    from services.up.results_owner import prepare
    fresh = tmp_path / "fresh"  # what Docker makes for a mount of a missing host folder
    assert prepare(fresh, 10001, 10001) is None and fresh.stat().st_uid == 10001
    theirs = tmp_path / "theirs"  # somebody's folder, with files: never taken over
    theirs.mkdir(mode=0o755)
    (theirs / "old.json").write_text("{}")
    why = prepare(theirs, 10001, 10001)
    assert "uid 10001 cannot write it" in why and theirs.stat().st_uid == 0
    (tmp_path / "file").write_text("")
    assert "is a file" in prepare(tmp_path / "file", 10001, 10001)
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    assert prepare(shared, 10001, 10001) is None and shared.stat().st_uid == 0  # untouched


def test_a_bad_ros2_domain_or_namespace_is_refused_before_starting() -> None:
    done = up("--ros2", "--ros-domain", "300", "--ros-namespace", "robot 1",
              "--zenoh-listen", f"tcp/127.0.0.1:{free_port()}", "--no-viewer")
    assert done.returncode == 2, done.stderr
    assert "domain id 300" in done.stderr and "'robot 1'" in done.stderr
    assert "started" not in done.stdout
