"""What made a result: the project's revision and the versions of the packages its
numbers depend on, so a stored result that a fresh machine does not reproduce can be
told apart from a regression."""

from __future__ import annotations

import functools
import subprocess
from importlib import metadata
from pathlib import Path

# the packages whose versions can change a trial's numbers
PACKAGES = ("pybullet", "numpy", "scipy", "shapely", "eclipse-zenoh", "msgpack")
ROOT = Path(__file__).resolve().parent.parent
GIT_TIMEOUT_S = 5.0


def _version(package: str) -> str | None:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return None


def _revision() -> str:
    """The checkout's commit (``+dirty`` with uncommitted changes to tracked files), or
    the installed package's version where there is no checkout (an image)."""
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short=12", "HEAD"],
                              capture_output=True, text=True, timeout=GIT_TIMEOUT_S)
        if head.returncode == 0 and head.stdout.strip():
            dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain",
                                    "--untracked-files=no"], capture_output=True, text=True,
                                   timeout=GIT_TIMEOUT_S).stdout.strip()
            return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return f"zencomp {_version('zencomp') or 'unknown'}"


@functools.cache
def made_with() -> dict:
    """``{"revision": ..., "packages": {name: version}}`` for this process."""
    return {"revision": _revision(), "packages": {p: _version(p) for p in PACKAGES}}


def version_differences(stored: dict | None) -> list[str]:
    """How the packages a stored result names differ from this process's, as
    ``name stored -> now`` lines (empty: the same, or the result names none)."""
    if not stored:
        return []
    now = made_with()["packages"]
    return [f"{name} {was} -> {now.get(name)}" for name, was in
            sorted(stored.get("packages", {}).items()) if now.get(name) != was]


def rerun_verdict(stored: dict, fresh: dict) -> str:
    """``same``, ``regression`` or ``other versions: ...`` for a stored result and its
    rerun (both without wall-clock fields): a difference counts as a regression only
    when the stored result was made under the packages this process has."""
    if all(fresh.get(k) == v for k, v in stored.items() if k != "made_with"):
        return "same"
    differences = version_differences(stored.get("made_with"))
    return f"other versions: {', '.join(differences)}" if differences else "regression"
