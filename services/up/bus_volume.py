"""``python -m services.up.bus_volume FOLDER PROFILE UID GID``: compose's bus, made per run.

Compose runs this once, as root and without a network, before its routers start. It
writes into ``FOLDER`` (a volume every service mounts at the same path) what ``zencomp
up`` writes into its private folder (:class:`services.up.access.StackAccess`): the public
router's and the stack router's configs and a ``<role>.json5`` per role, naming the stack
router's unix socket in the folder. With PROFILE ``secured`` (the default) every role gets a
fresh password and the routers enforce :data:`shared.access.ROLES`; with ``open`` the same
two routers run with neither. The folder is given to the services' user, mode 0700.

While a stack router answers on the folder's socket (``docker compose up`` again on a
running stack), its logins are kept: a service that restarts must still get in.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path

from services.up.access import StackAccess, answers

log = logging.getLogger("zencomp.bus")

PROFILES = ("secured", "open")
PUBLIC_ENDPOINT = "tcp/0.0.0.0:7447"  # the public router, inside its container


def compose_access(folder: Path) -> StackAccess:
    """The folder's endpoints as compose's routers and services see them."""
    return StackAccess(folder, PUBLIC_ENDPOINT)


def prepare(folder: Path, profile: str, uid: int, gid: int) -> str:
    """Write (or keep) the folder's files for ``profile``; says which it did."""
    access = compose_access(folder)
    if answers(folder / "stack.sock"):
        return f"a stack router is running on {folder}: its logins are kept"
    folder.mkdir(parents=True, exist_ok=True)
    for stale in folder.iterdir():
        if stale.is_file() or stale.is_socket():
            stale.unlink()
    access.write(secured=profile == "secured")
    for path in (folder, *folder.iterdir()):
        os.chown(path, uid, gid)
    folder.chmod(0o700)
    return (f"{profile} bus: fresh logins for every role in {folder}" if profile == "secured"
            else f"open bus (no logins, anyone may put anything): {folder}")


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="zencomp: %(message)s")
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 4 or not (args[2].isdigit() and args[3].isdigit()):
        log.error("usage: python -m services.up.bus_volume FOLDER PROFILE UID GID")
        return 2
    if args[1] not in PROFILES:
        log.error("ZENCOMP_ZENOH_PROFILE=%s: use %s (the default) or %s", args[1], *PROFILES)
        return 2
    try:
        log.info("%s", prepare(Path(args[0]), args[1], int(args[2]), int(args[3])))
    except OSError as exc:
        log.error("cannot write the bus's files: %s", exc)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
