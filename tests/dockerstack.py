"""Helpers to drive the compose stack from tests and benchmarks (Docker CLI only)."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

from tests.conftest import free_port

ROOT = Path(__file__).resolve().parent.parent


def compose_command() -> list[str] | None:
    """``docker compose`` (v2) where it works, else ``docker-compose``, else None."""
    if shutil.which("docker") and subprocess.run(["docker", "compose", "version"],
                                                 capture_output=True).returncode == 0:
        return ["docker", "compose"]
    if shutil.which("docker-compose"):
        return ["docker-compose"]
    return None


def engine_available() -> bool:
    return bool(shutil.which("docker")) and subprocess.run(
        ["docker", "info"], capture_output=True).returncode == 0 and compose_command() is not None


def build_image() -> str:
    """zencomp:latest on a locally made Debian base (no registry needed).

    CI builds it once before the tests, with a time budget of its own, and names it in
    ``ZENCOMP_IMAGE``; otherwise the first Docker test builds it here.
    """
    built = os.environ.get("ZENCOMP_IMAGE")
    rc_file = os.environ.get("ZENCOMP_IMAGE_BUILD_RC")
    if rc_file:  # CI builds it beside the other tests: wait for that build, never an old image
        rc = Path(rc_file)
        deadline = time.monotonic() + 1800
        while not rc.exists() and time.monotonic() < deadline:
            time.sleep(1.0)
        code = rc.read_text().strip() if rc.exists() else "timeout"
        if code != "0":
            log = Path(os.environ.get("ZENCOMP_IMAGE_BUILD_LOG", "/dev/null"))
            tail = "\n".join(log.read_text(errors="replace").splitlines()[-60:]) \
                if log.is_file() else ""
            raise RuntimeError(f"the image build ended with {code}:\n{tail}")
    if built and subprocess.run(["docker", "image", "inspect", built],
                                capture_output=True).returncode == 0:
        return built
    out = subprocess.run(["bash", str(ROOT / ".ci" / "base-image.sh")], cwd=ROOT, check=True,
                         capture_output=True, text=True, timeout=1800)
    return out.stdout.strip().splitlines()[-1]


def image_size_mb(image: str) -> float:
    size = subprocess.run(["docker", "image", "inspect", image, "--format", "{{.Size}}"],
                          capture_output=True, text=True, check=True).stdout
    return int(size) / 1e6


class Stack:
    """One compose project with its own router port and results folder."""

    def __init__(self, project: str, port: int, results: Path, make_results: bool = True,
                 **env: str) -> None:
        """``make_results=False`` leaves the results folder to Docker, as on a fresh clone."""
        self.base = [*compose_command(), "-p", project, "-f", str(ROOT / "compose.yaml")]
        if make_results:
            results.mkdir(parents=True, exist_ok=True)
            results.chmod(0o777)  # the containers write as the unprivileged user 10001
        self.viewer_port = free_port()
        self.env = {**os.environ, "ZENCOMP_ROUTER_PORT": str(port),
                    "ZENCOMP_VIEWER_PORT": str(self.viewer_port),
                    "ZENCOMP_RESULTS_DIR": str(results), **env}

    def run(self, *args: str, timeout_s: float = 300, check: bool = True
            ) -> subprocess.CompletedProcess:
        return subprocess.run([*self.base, *args], cwd=ROOT, env=self.env, text=True,
                              capture_output=True, timeout=timeout_s, check=check)
