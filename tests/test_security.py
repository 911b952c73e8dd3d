"""The documented router authentication works: clients without the credentials are refused."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT, free_port

pytestmark = pytest.mark.integration
DOCS = ROOT / "docs" / "zenoh"


def health(*args: str) -> int:
    return subprocess.run([sys.executable, "-m", "services", "health", *args], cwd=ROOT,
                          capture_output=True, timeout=30).returncode


def test_router_with_user_password_auth_refuses_strangers(services, tmp_path: Path) -> None:
    port = free_port()
    config = tmp_path / "router-auth.json5"
    config.write_text((DOCS / "router-auth.json5").read_text()
                      .replace("/etc/zencomp/credentials.txt", str(DOCS / "credentials.txt"))
                      .replace("tcp/0.0.0.0:7447", f"tcp/127.0.0.1:{port}"))
    endpoint = f"tcp/127.0.0.1:{port}"
    services("router", "--zenoh-config", str(config), "--listen", endpoint)
    deadline = time.monotonic() + 20
    while health("--zenoh-config", str(DOCS / "client-auth.json5"), "--connect", endpoint) \
            and time.monotonic() < deadline:
        time.sleep(0.2)
    assert health("--zenoh-config", str(DOCS / "client-auth.json5"), "--connect", endpoint) == 0
    assert health("--connect", endpoint) == 1
    wrong = tmp_path / "wrong.json5"
    wrong.write_text((DOCS / "client-auth.json5").read_text().replace("change-me", "guess"))
    assert health("--zenoh-config", str(wrong), "--connect", endpoint) == 1
