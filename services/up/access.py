"""The secured stack ``zencomp up`` starts by default: per-run logins and two routers.

Zenoh refuses every client without a login on a router that checks logins, so one router
cannot both tell the stack's roles apart and let anyone in. ``zencomp up`` runs two:

- the *stack router*, on a unix socket in a private folder (0700), where every service
  logs in as its role (fresh passwords each run) and may put and hold only its role's
  keys and tokens (:data:`shared.access.ROLES`);
- the *public router*, on ``--zenoh-listen``, where anyone may connect without a login,
  subscribe to everything, query, and put only what an operator may
  (:data:`shared.access.ANYONE`). The stack router dials it over a second socket in the
  private folder, the one link the public router trusts.

A trusted client of the user's own logs in with one of the folder's role files:
``--zenoh-config <folder>/<role>.json5`` (which also names the stack router's socket).
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

from shared.access import ANYONE, ROLES, access_control
from shared.config import ConfigError

# every link protocol but the unix socket the stack router uses: anyone's
PUBLIC_PROTOCOLS = ["tcp", "udp", "tls", "quic", "ws", "unixpipe", "serial", "vsock"]
NO_MULTICAST = {"multicast": {"enabled": False}}


def private_root() -> Path:
    """Where each stack's private folder lives: the user's runtime folder, else a folder of
    this user's own in the temporary folder."""
    runtime = os.environ.get("XDG_RUNTIME_DIR")
    return Path(runtime) / "zencomp" if runtime else \
        Path(tempfile.gettempdir()) / f"zencomp-{os.getuid()}"


@dataclass(frozen=True)
class StackAccess:
    """The private folder of one secured stack and the endpoints in it."""

    folder: Path
    public: str  # what users connect to (zencomp up --zenoh-listen)

    @property
    def stack_endpoint(self) -> str:
        return f"unixsock-stream/{self.folder / 'stack.sock'}"

    @property
    def relay_endpoint(self) -> str:
        return f"unixsock-stream/{self.folder / 'public.sock'}"

    def role_file(self, role: str) -> Path:
        return self.folder / f"{role}.json5"

    @property
    def stack_router_file(self) -> Path:
        return self.folder / "stack-router.json5"

    @property
    def public_router_file(self) -> Path:
        return self.folder / "public-router.json5"

    def routers(self) -> list[tuple[str, tuple[str, ...]]]:
        """The public router on ``public`` and the stack's own behind it: (name, arguments)."""
        return [("router", ("--zenoh-config", str(self.public_router_file),
                            f"--listen={self.public}", f"--listen={self.relay_endpoint}")),
                ("stack-bus", ("--zenoh-config", str(self.stack_router_file),
                               f"--listen={self.stack_endpoint}",
                               f"--connect={self.relay_endpoint}"))]

    def prepare(self) -> None:
        """Make the folder (only this user may enter it) with fresh logins for every role;
        the folders of stacks that were killed (no router answers on their socket) go."""
        _private_folder(self.folder)
        for other in self.folder.parent.iterdir():
            if other != self.folder and other.is_dir() and not answers(other / "stack.sock"):
                shutil.rmtree(other, ignore_errors=True)
        self.write()

    def write(self, secured: bool = True) -> None:
        """The routers' and every role's files in the folder: fresh logins and access
        control, or (``secured=False``, compose's open profile) the same two routers with
        neither."""
        for sock in ("stack.sock", "public.sock"):
            (self.folder / sock).unlink(missing_ok=True)  # left by a killed run
        passwords = {role: secrets.token_urlsafe(24) for role in ROLES}
        dictionary = self.folder / "credentials.txt"
        dictionary.unlink(missing_ok=True)
        if secured:
            _write(dictionary, "".join(f"{r}:{p}\n" for r, p in passwords.items()))
        for role, password in passwords.items():
            login = {"auth": {"usrpwd": {"user": role, "password": password}}}
            _write(self.role_file(role), json.dumps({
                "mode": "client", "connect": {"endpoints": [self.stack_endpoint]},
                "scouting": NO_MULTICAST, **({"transport": login} if secured else {})},
                indent=1))
        # the public router, known to the stack's by an id made for this run: what comes
        # through it is anyone's (a role logged in has its own rights, not anyone's)
        public_id = f"{secrets.randbits(127) | 1 << 126:x}"
        subjects = {role: {"usernames": [role]} for role in ROLES}
        subjects["public"] = {"zids": [public_id]}
        checks = {"transport": {"auth": {"usrpwd": {"dictionary_file": str(dictionary)}}},
                  "access_control": access_control(subjects, {**ROLES, "public": ANYONE})}
        _write(self.stack_router_file, json.dumps({
            "mode": "router", "scouting": NO_MULTICAST, **(checks if secured else {})},
            indent=1))
        public = {"access_control": access_control(
            {"stack": {"link_protocols": ["unixsock-stream"]},
             "anyone": {"link_protocols": PUBLIC_PROTOCOLS}},
            {"stack": None, "anyone": ANYONE})}
        _write(self.public_router_file, json.dumps({
            "mode": "router", "id": public_id, "scouting": NO_MULTICAST,
            **(public if secured else {})},
            indent=1))


def _private_folder(folder: Path) -> None:
    """``folder`` and its parent, this user's alone (0700), or a ConfigError saying why not."""
    for part in (folder.parent, folder):
        part.mkdir(mode=0o700, exist_ok=True)
        info = part.stat()
        if info.st_uid != os.getuid() or stat.S_IMODE(info.st_mode) & 0o077:
            raise ConfigError(f"{part} is not this user's alone (owner {info.st_uid}, mode "
                              f"{stat.S_IMODE(info.st_mode):o}): remove it, or run with --open")


def answers(sock: Path) -> bool:
    """Whether a router listens on this unix socket (a stack is running there)."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
        try:
            probe.connect(str(sock))
        except OSError:
            return False
    return True


def _write(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as out:
        out.write(text)
