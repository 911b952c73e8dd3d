"""Finding and loading world files: ``box1`` or ``path/to/world.toml`` -> :class:`World`.

A world file is validated as it loads (:mod:`shared.world_schema`); every error names
the file, the key and the fix.
"""

from __future__ import annotations

import difflib
import os
import tomllib
from pathlib import Path

from shared.world import World, WorldError
from shared.world_gen import generate, parse_name
from shared.world_schema import parse_world

REPO_WORLDS = Path(__file__).resolve().parent.parent / "worlds"
# the world every entry point defaults to (zencomp up, trial, each service, compose)
DEFAULT_WORLD = "box1"


def world_search_path() -> list[Path]:
    """Folders searched for ``<name>.toml``: $ZENCOMP_WORLDS, ./worlds, the checkout's worlds/."""
    dirs = [Path(p) for p in os.environ.get("ZENCOMP_WORLDS", "").split(os.pathsep) if p]
    return [*dirs, Path.cwd() / "worlds", REPO_WORLDS]


def available_worlds() -> list[str]:
    names = {p.stem for d in world_search_path() if d.is_dir() for p in d.glob("*.toml")}
    return sorted(names)


def resolve_world(name_or_path: str | Path) -> Path:
    """Path of a world given as a file path or a bare name such as ``box1`` (a generated
    world's name, ``gen:42``, stands for itself)."""
    if parse_name(str(name_or_path)) is not None:
        return Path(str(name_or_path))
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.is_file():
        if not path.is_file():
            raise WorldError(f"world file {path} does not exist")
        return path
    for folder in world_search_path():
        candidate = folder / f"{name_or_path}.toml"
        if candidate.is_file():
            return candidate
    known = available_worlds()
    hint = difflib.get_close_matches(str(name_or_path), known, n=1)
    raise WorldError(f"no world named {name_or_path!r}"
                     + (f"; did you mean {hint[0]!r}?" if hint else "")
                     + f" (known: {', '.join(known) or 'none'}, and generated ones such as "
                       "gen:42 or gen-doors:42; set ZENCOMP_WORLDS to add a folder)")


def load_world(name_or_path: str | Path) -> World:
    """Load and validate a world by name or path, or generate one (``gen:42``)."""
    generated = parse_name(str(name_or_path))
    if generated is not None:
        return parse_world(generate(generated), Path(str(name_or_path)))
    path = resolve_world(name_or_path)
    try:
        with path.open("rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise WorldError(f"{path}: not valid TOML ({exc})") from exc
    return parse_world(data, path)
