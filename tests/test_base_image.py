"""The offline image build warns before it takes over a tag that already names an image.

``docker`` (and ``id``, ``debootstrap``, ``apt-get``, ``chroot``) are stand-ins on PATH: the
script stops at its first step that needs root, and nothing is built or removed.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / ".ci" / "base-image.sh"
DOCKER = """#!/bin/sh
echo "$*" >> "$CALLS"
if [ "$1 $2" = "image inspect" ]; then
    eval "tag=\\${$#}"
    case "$*" in *zencomp.inputs*) echo stale; exit 0 ;; esac
    [ "$tag" = "$EXISTING" ] && { echo "sha256:0ld1d (created 2024-05-01)"; exit 0; }
    exit 1
fi
exit 1
"""


def run(tmp_path: Path, existing: str, *tags: str, **env: str) -> tuple[str, str]:
    """The script's stderr and the docker calls it made."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir(exist_ok=True)
    (bin_dir / "docker").write_text(DOCKER)
    (bin_dir / "id").write_text("#!/bin/sh\necho 1000\n")
    for tool in ("debootstrap", "apt-get", "chroot"):
        (bin_dir / tool).write_text("#!/bin/sh\nexit 1\n")
    for tool in bin_dir.iterdir():
        tool.chmod(0o755)
    calls = tmp_path / "calls"
    calls.write_text("")
    base = {k: v for k, v in os.environ.items() if not k.startswith("ZENCOMP_")}
    done = subprocess.run(
        ["bash", str(SCRIPT), *tags], capture_output=True, text=True, timeout=60,
        env={**base, **env, "PATH": f"{bin_dir}:{os.environ['PATH']}",
             "CALLS": str(calls), "EXISTING": existing})
    assert done.returncode != 0  # stopped where it needs root: nothing was built
    return done.stderr, calls.read_text()


def test_an_existing_image_of_the_tag_is_named_before_it_is_replaced(tmp_path: Path) -> None:
    err, calls = run(tmp_path, "zencomp:latest")
    assert "warning: zencomp:latest already names image sha256:0ld1d" in err
    assert "ZENCOMP_IMAGE" in err  # how to keep it
    assert not any(line.split()[:1] in (["build"], ["rmi"], ["import"]) or
                   line.startswith("image rm") for line in calls.splitlines())


def test_a_tag_of_ones_own_leaves_the_other_image_unmentioned(tmp_path: Path) -> None:
    err, _ = run(tmp_path, "zencomp:latest", ZENCOMP_IMAGE="mine:dev",
                 ZENCOMP_BASE_IMAGE="mine-base:dev")
    assert "warning" not in err
    err, _ = run(tmp_path, "mine:dev", "mine:dev")
    assert "warning: mine:dev already names image sha256:0ld1d" in err


def test_a_free_tag_gets_no_warning(tmp_path: Path) -> None:
    err, _ = run(tmp_path, "")
    assert "warning" not in err
