"""A reader that stops early (``zencomp doctor | head``) ends a command quietly, exit 141."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from services.cli.main import SIGPIPE_EXIT

ROOT = Path(__file__).resolve().parent.parent
COMMANDS = [["doctor", "--listen-s", "0.2", "--mode", "peer"], ["keys"], ["world", "list"],
            ["world", "generate", "--seed", "1"]]
HELP = [["--help"], ["up", "--help"], ["doctor", "--help"]]


def run_into_closed_pipe(args: list[str]) -> subprocess.CompletedProcess:
    """``zencomp ARGS`` writing into a pipe whose reader is gone before it writes."""
    read, write = os.pipe()
    os.close(read)
    try:
        return subprocess.run([sys.executable, "-m", "services", *args], stdout=write,
                              stderr=subprocess.PIPE, text=True, cwd=ROOT, timeout=60)
    finally:
        os.close(write)


@pytest.mark.parametrize("args", COMMANDS, ids=" ".join)
def test_a_closed_pipe_ends_the_command_quietly(args: list[str]) -> None:
    done = run_into_closed_pipe(args)
    assert "Traceback" not in done.stderr and "BrokenPipeError" not in done.stderr, done.stderr
    assert done.returncode == SIGPIPE_EXIT == 141


@pytest.mark.parametrize("args", HELP, ids=" ".join)
def test_help_into_a_closed_pipe_is_quiet(args: list[str]) -> None:
    done = run_into_closed_pipe(args)  # argparse drops the failed write itself: exit 0
    assert "Traceback" not in done.stderr and done.returncode in (0, SIGPIPE_EXIT)


def test_a_reader_that_leaves_early_gets_no_traceback() -> None:
    shell = subprocess.run(
        f"{sys.executable} -m services keys --markdown | head -n 1; exit ${{PIPESTATUS[0]}}",
        shell=True, executable="/bin/bash", capture_output=True, text=True, cwd=ROOT,
        timeout=60)
    assert shell.stdout.strip() and shell.stdout.count("\n") == 1
    assert "Traceback" not in shell.stderr and shell.returncode in (0, SIGPIPE_EXIT)


def test_every_command_but_ros2_runs_without_the_ros2_extra() -> None:
    """The image and a plain install carry no rosbags: the CLI must not need it."""
    code = ("import sys; sys.modules['rosbags'] = None; sys.modules['xxhash'] = None; "
            "from services.cli.main import main; "
            "print('world list:', main(['world', 'list'])); main(['ros2', '--help'])")
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert "box1" in run.stdout and "world list: 0" in run.stdout, run.stderr[-2000:]
    assert run.returncode == 2 and "needs the ros2 extra" in run.stderr  # said why
