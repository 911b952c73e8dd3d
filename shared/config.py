"""Typed configuration: the one error type for bad settings, number checks, and flags.

Every config is a frozen dataclass validated in ``__post_init__``. A field becomes a
command-line flag of the same name (``rate_hz`` -> ``--rate-hz``) through
:func:`add_config_flags`, and :func:`config_from_flags` builds the dataclass back from
the parsed flags, so no shell copies flags into a config by hand.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import math
import os
import re
from collections.abc import Iterable, Mapping
from typing import Any, TypeVar

C = TypeVar("C")


class ConfigError(ValueError):
    """A setting that cannot be used; the message names it and says what is allowed.

    Shells report it as a usage error (exit 2, no traceback). Any other exception is
    a bug and keeps its traceback.
    """


def check_numbers(config: Any, *, nonnegative: tuple[str, ...] = (),
                  unchecked: tuple[str, ...] = ()) -> None:
    """Every numeric field of ``config`` must be finite and > 0 (>= 0 if listed)."""
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.name in unchecked or isinstance(value, bool) or not isinstance(value, int | float):
            continue
        low_ok = value >= 0 if f.name in nonnegative or "*" in nonnegative else value > 0
        if not math.isfinite(value) or not low_ok:
            bound = ">= 0" if f.name in nonnegative or "*" in nonnegative else "> 0"
            raise ConfigError(f"{type(config).__name__}.{f.name} must be a finite number "
                              f"{bound}, got {value!r}")


def require(config: Any, checks: Iterable[tuple[bool, str]]) -> None:
    """Raise a :class:`ConfigError` naming ``config``'s class and its first failed check.

    ``checks`` are ``(holds, what must hold)`` pairs, e.g. ``(self.rate_hz > 0, "rate_hz
    must be > 0")``: the one way a config states its rules beyond :func:`check_numbers`.
    """
    for ok, problem in checks:
        if not ok:
            raise ConfigError(f"{type(config).__name__}: {problem}")


def doc(default: Any, help_text: str) -> Any:
    """A config field with a help text for its command-line flag."""
    return dataclasses.field(default=default, metadata={"help": help_text})


def _flag_fields(cls: type) -> list[dataclasses.Field]:
    """Fields that can be flags: scalars (numbers, strings, booleans) with a default."""
    scalar = {"int": int, "float": float, "str": str, "bool": bool}
    return [f for f in dataclasses.fields(cls)
            if f.default is not dataclasses.MISSING
            and (f.type if isinstance(f.type, str) else f.type.__name__) in scalar]


def _parse_bool(text: str) -> bool:
    if text.lower() in ("1", "true", "yes", "on"):
        return True
    if text.lower() in ("0", "false", "no", "off"):
        return False
    raise argparse.ArgumentTypeError(f"expected true or false, got {text!r}")


def add_config_flags(parser: argparse.ArgumentParser, cls: type, *,
                     env: Mapping[str, str] | None = None,
                     aliases: Mapping[str, str] | None = None,
                     skip: tuple[str, ...] = ()) -> None:
    """One flag per scalar field of the dataclass ``cls``, defaulting to the field's default.

    ``env`` maps a field to an environment variable that overrides its default;
    ``aliases`` gives a field an extra flag spelling (kept for older command lines).
    """
    env, aliases = env or {}, aliases or {}
    casts = {"int": int, "float": float, "str": str, "bool": _parse_bool}
    group = parser.add_argument_group(f"{cls.__name__} (see its docstring)")
    for f in _flag_fields(cls):
        if f.name in skip:
            continue
        kind = f.type if isinstance(f.type, str) else f.type.__name__
        default = f.default
        variable = env.get(f.name)
        if variable and os.environ.get(variable):
            default = casts[kind](os.environ[variable])
        names = [f"--{f.name.replace('_', '-')}"]
        if f.name in aliases:
            names.append(aliases[f.name])
        help_text = f.metadata.get("help", "") + (f" (env {variable})" if variable else "")
        group.add_argument(*names, dest=f"cfg_{f.name}", type=casts[kind], default=default,
                           help=help_text or " ")


def config_from_flags(args: argparse.Namespace, cls: type[C], **fixed: Any) -> C:
    """The dataclass ``cls`` from flags added by :func:`add_config_flags` (plus ``fixed``)."""
    values = {f.name: getattr(args, f"cfg_{f.name}") for f in _flag_fields(cls)
              if hasattr(args, f"cfg_{f.name}")}
    return cls(**{**values, **fixed})


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Adds ``(default: X)`` to a flag's help only where it says something new.

    A help text that states its default itself (``(default: drawn)``, ``; default ...``)
    keeps its own words, and a default of ``None`` or ``""`` (nothing given) adds nothing.
    """

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if action.default in (None, "") or STATED_DEFAULT.search(text):
            return text
        return super()._get_help_string(action) or ""


STATED_DEFAULT = re.compile(r"(\(|; )default\b|%\(default\)")


class CommandParser(argparse.ArgumentParser):
    """An argument parser whose errors suggest the closest flag or choice.

    An unknown flag is reported by the parser of the subcommand it was given to (with
    that subcommand's usage), with the nearest known flag: ``--behavior`` -> ``--behaviour``.
    """

    def parse_args(self, args=None, namespace=None):  # type: ignore[override]
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            target = self._chosen_subparser(parsed) or self
            flags = [o for a in target._actions for o in a.option_strings]
            hints = [hint for e in extras if e.startswith("-")
                     for hint in difflib.get_close_matches(e.split("=")[0], flags, n=1)]
            target.error(f"unrecognized arguments: {' '.join(extras)}"
                         + (f"; did you mean {hints[0]}?" if hints else ""))
        return parsed

    def _chosen_subparser(self, parsed: argparse.Namespace) -> argparse.ArgumentParser | None:
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                chosen = action.choices.get(getattr(parsed, action.dest, None) or "")
                if isinstance(chosen, CommandParser):
                    return chosen._chosen_subparser(parsed) or chosen
        return None

    def error(self, message: str):  # type: ignore[override]
        if message.startswith("argument ") and "invalid choice: " in message:
            wrong = message.split("invalid choice: ", 1)[1].split(" ")[0].strip("'")
            choices = [c.strip("' ,)") for c in message.split("(choose from ", 1)[-1].split()]
            hint = difflib.get_close_matches(wrong, choices, n=1)
            if hint:
                message += f"; did you mean {hint[0]!r}?"
        super().error(message)
