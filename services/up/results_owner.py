"""``python -m services.up.results_owner FOLDER UID GID``: a results folder the services can write.

Compose runs this once, as root, before the services that write results. A host folder
that did not exist is made by Docker for the mount, empty and owned by root: it is given
to the services' user (``ZENCOMP_UID``, 10001 by default). One the user cannot write for
any other reason (a file in the way, someone else's folder, a read-only mount) is said in
one line with the fix, and the services that would write into it do not start.
"""

from __future__ import annotations

import logging
import os
import stat
import sys
from pathlib import Path

log = logging.getLogger("zencomp.results")

FIX = ("run compose with ZENCOMP_UID=$(id -u) ZENCOMP_GID=$(id -g), or make it writable "
       "(chmod a+rwx), or name another folder in ZENCOMP_RESULTS_DIR")


def writable_by(info: os.stat_result, uid: int, gid: int) -> bool:
    """Whether a folder with ``info`` lets ``uid:gid`` make files in it (mode bits)."""
    mode = info.st_mode
    if info.st_uid == uid:
        return mode & (stat.S_IWUSR | stat.S_IXUSR) == stat.S_IWUSR | stat.S_IXUSR
    if info.st_gid == gid:
        return mode & (stat.S_IWGRP | stat.S_IXGRP) == stat.S_IWGRP | stat.S_IXGRP
    return mode & (stat.S_IWOTH | stat.S_IXOTH) == stat.S_IWOTH | stat.S_IXOTH


def prepare(folder: Path, uid: int, gid: int) -> str | None:
    """Make ``folder`` writable for ``uid:gid`` if it is Docker's fresh one; else why not."""
    if folder.exists() and not folder.is_dir():
        return f"{folder} is a file, not a folder"
    folder.mkdir(parents=True, exist_ok=True)
    if os.statvfs(folder).f_flag & os.ST_RDONLY:
        return f"{folder} is mounted read-only"
    info = folder.stat()
    if writable_by(info, uid, gid):
        return None
    if info.st_uid == 0 and not any(folder.iterdir()):  # made for the mount just now
        os.chown(folder, uid, gid)
        return None
    return (f"the results folder is owned by uid {info.st_uid} (mode "
            f"{stat.S_IMODE(info.st_mode):o}) and uid {uid} cannot write it")


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="zencomp: %(message)s")
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 3 or not (args[1].isdigit() and args[2].isdigit()):
        log.error("usage: python -m services.up.results_owner FOLDER UID GID")
        return 2
    why = prepare(Path(args[0]), int(args[1]), int(args[2]))
    if why is not None:
        log.error("cannot write results: %s; %s", why, FIX)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
