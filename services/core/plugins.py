"""Controllers named on the command line: a built-in or a user's plug-in file.

A reference is ``NAME`` or ``NAME:PRESET`` for a built-in (``sweep``, ``sweep:final``)
or ``path/to/file.py:ClassName`` for a plug-in, whose settings come from an
optional TOML file (``--controller-config``) and reach it as a dict. Problems in
the file (missing, not Python, no such class, no ``step``) are usage errors that
name the file and the fix.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import sys
import tempfile
import tomllib
import traceback
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from services.core.registry import CONTROLLERS
from shared.config import ConfigError
from shared.roles.controller import Controller
from shared.roles.plugin import ControllerError, PluginController
from shared.world import World

SHIPPED: dict[str, str] = {}  # a plug-in file's path where it was written -> its copy here


def receive_files(files: dict[str, bytes]) -> None:
    """Put plug-in files shipped from another machine in place, under a folder of this
    one's that only this user can write, so that references to their original paths load
    the copies. A copy already there is used only if it holds the same bytes; each write
    goes through a temporary file of its own (workers may write the same file at once)."""
    root = Path(tempfile.gettempdir()) / f"zencomp-plugins-{os.getuid()}"
    root.mkdir(mode=0o700, exist_ok=True)
    if root.is_symlink() or root.stat().st_uid != os.getuid():
        raise ConfigError(f"{root} is not this user's own folder: plug-in files are not "
                          "put there")
    for path, data in files.items():
        digest = hashlib.sha256(path.encode() + b"\0" + data).hexdigest()[:24]
        copy = root / digest / Path(path).name
        if not (copy.is_file() and copy.read_bytes() == data):
            copy.parent.mkdir(mode=0o700, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=copy.parent, suffix=".part")
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
            os.replace(tmp, copy)
        SHIPPED[path] = str(copy)


def local_path(path: str) -> str:
    """Where the file at ``path`` is on this machine: its shipped copy, else itself."""
    return SHIPPED.get(path, path)


@dataclass(frozen=True)
class ControllerRef:
    """A parsed reference: a built-in (name, preset) or a plug-in (path, class)."""

    name: str               # built-in name, or the plug-in's class name
    preset: str = ""        # built-ins only; empty: the controller's default
    path: str = ""          # plug-ins only, absolute

    @property
    def is_plugin(self) -> bool:
        return bool(self.path)

    @property
    def spec(self) -> str:
        """The canonical text, as stored in a trial spec."""
        return f"{self.path}:{self.name}" if self.is_plugin else self.name

    @property
    def label(self) -> str:
        """A short name for ids and tables."""
        return self.name if self.is_plugin else f"{self.name}:{self.preset}"


def parse_ref(text: str) -> ControllerRef:
    """``sweep``, ``sweep:final`` or ``file.py:ClassName`` (the path made absolute)."""
    head, sep, tail = text.rpartition(":")
    if sep and head.endswith(".py"):
        if not tail.isidentifier():
            raise ConfigError(f"--controller {text!r}: {tail!r} is not a class name")
        path = Path(head).expanduser().resolve()
        if not Path(local_path(str(path))).is_file():
            raise ConfigError(f"--controller {text!r}: no file {path}")
        return ControllerRef(tail, path=str(path))
    name, _, preset = text.partition(":")
    kind = CONTROLLERS.get(CONTROLLERS.check(name))
    preset = preset or kind.default_preset
    kind.preset(preset)  # a ConfigError naming the presets if unknown
    return ControllerRef(name, preset=preset)


def load_class(path: str, name: str) -> type:
    """The class ``name`` from the Python file ``path``, imported once per process."""
    module_name = "zencomp_plugin_" + hashlib.sha1(path.encode()).hexdigest()[:12]
    module = sys.modules.get(module_name)
    if module is None:
        spec = importlib.util.spec_from_file_location(module_name, local_path(path))
        if spec is None or spec.loader is None:
            raise ConfigError(f"{path}: not a Python file")
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except SyntaxError as exc:
            raise ConfigError(f"{path}:{exc.lineno}: {exc.msg}") from exc
        sys.modules[module_name] = module
    cls = getattr(module, name, None)
    if not isinstance(cls, type):
        found = [n for n, v in vars(module).items() if isinstance(v, type)
                 and callable(getattr(v, "step", None)) and v.__module__ == module_name]
        raise ConfigError(f"{path} has no class {name!r}"
                          + (f"; controller classes there: {', '.join(found)}" if found else ""))
    if not callable(getattr(cls, "step", None)):
        raise ConfigError(f"{path}: {name} has no step(obs) method")
    return cls


def load_config(path: str) -> dict:
    """A plug-in's settings from a TOML file (empty path: no settings)."""
    if not path:
        return {}
    try:
        with open(local_path(path), "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as exc:
        raise ConfigError(f"--controller-config {path}: no such file") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"--controller-config {path}: not valid TOML ({exc})") from exc


def make_controller(ref: ControllerRef, config_path: str, rng: np.random.Generator,
                    world: World) -> Controller:
    """The controller a reference names, with its own random stream."""
    if not ref.is_plugin:
        return CONTROLLERS.get(ref.name).make(ref.preset, rng, world)
    cls = load_class(ref.path, ref.name)
    config = load_config(config_path)
    try:
        plugin = cls(config, rng)
    except Exception as exc:  # the user's constructor: the trial fails with its traceback
        raise ControllerError(f"{ref.name}(config, rng) raised {type(exc).__name__}: {exc}",
                              traceback.format_exc()) from exc
    return PluginController(plugin, ref.name)
