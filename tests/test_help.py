"""``zencomp <command> --help`` states each flag's default at most once, and never as None."""

from __future__ import annotations

import argparse
import re

import pytest

from services.cli.main import parser
from services.foxglove.__main__ import main as foxglove_main


def commands(top: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """Every (sub)command's name path and parser, nested ones (``world generate``) included."""
    yield path, top
    for action in top._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from commands(sub, (*path, name))


def flag_entries(help_text: str) -> list[str]:
    """The help of each flag: from its ``  --flag`` line to the next one or a blank line."""
    return [" ".join(entry.split()) for entry in
            re.split(r"\n(?=  -)|\n\n", help_text) if entry.lstrip().startswith("-")]


HELP = {" ".join(path) or "zencomp": p.format_help() for path, p in commands(parser())}


def test_every_command_is_looked_at() -> None:
    assert {"up", "trial", "campaign", "world generate", "doctor"} <= set(HELP)


@pytest.mark.parametrize("command", sorted(HELP))
def test_no_flag_states_its_default_twice(command: str) -> None:
    twice = [entry for entry in flag_entries(HELP[command])
             if entry.count("(default:") > 1 or "(default: None)" in entry
             or "(default: )" in entry]
    assert not twice, f"zencomp {command} --help: {twice}"


def test_the_foxglove_flags_too(capsys) -> None:
    with pytest.raises(SystemExit):
        foxglove_main(["--help"])
    entries = flag_entries(capsys.readouterr().out)
    assert entries and all(entry.count("(default:") <= 1 for entry in entries)


def test_the_ros2_flags_too(capsys) -> None:
    from services.ros2.__main__ import main as ros2_main

    with pytest.raises(SystemExit):
        ros2_main(["--help"])
    entries = flag_entries(capsys.readouterr().out)
    assert any("--namespace" in e for e in entries)
    assert entries and all(entry.count("(default:") <= 1 for entry in entries)
