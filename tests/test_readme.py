"""The README's claims agree with its own tables, the measured docs and the registry."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

from services.core.registry import CONTROLLERS, TASKS

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def section(text: str, heading: str) -> str:
    """The text under a ``## heading`` up to the next one."""
    return text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]


def table_means(text: str, row: str) -> list[float]:
    """The ``mean (min) / contacts`` means of the first table row named ``row``."""
    line = next(line for line in text.splitlines() if line.startswith(f"| `{row}` |"))
    return [float(cell.split()[0]) for cell in line.strip("|").split("|")[1:]]


def headline() -> str:
    return " ".join(README.split("Headline results", 1)[1].split("\n\n", 1)[0].split())


def test_the_headline_quotes_the_range_its_table_shows() -> None:
    for row, name in (("sweep:final", "faithful sweep"), ("plan", "planner")):
        means = table_means(README, row)
        quoted = f"{min(means):g}-{max(means):g} %"
        assert quoted in headline(), f"the headline's {name} is not {quoted}"


def test_the_quick_start_names_its_controller_preset_and_measured_coverage() -> None:
    quick = " ".join(section(README, "Quick start").split())
    controller = TASKS.get("coverage").controller
    preset = CONTROLLERS.get(controller).default_preset
    assert f"`{controller}`" in quick and f"default `{preset}` preset" in quick
    docs = (ROOT / "docs" / "activity1.md").read_text()
    means = [float(line.split("|")[8].split()[0]) for line in docs.splitlines()
             if line.startswith(f"| box1 | {preset} | 10 |")]
    low, high = re.search(r"(\d+)-(\d+) % of the floor", quick).groups()
    assert means and (int(low), int(high)) == (round(min(means)), round(max(means)))


def test_the_readme_lists_every_registered_controller() -> None:
    listed = re.search(r"built-in controllers \(([^)]*)\)", " ".join(README.split())).group(1)
    assert set(re.findall(r"`([^`]+)`", listed)) == set(CONTROLLERS.names())


def test_the_readme_says_where_world_generate_writes(capsys) -> None:
    from services.cli.main import main

    said = " ".join(README.split("`zencomp world generate --seed S", 1)[1].split(";")[0:2])
    assert "standard output" in said and "`--out PATH`" in said
    row = next(line for line in (ROOT / "docs" / "commands.md").read_text().splitlines()
               if line.startswith("| `zencomp world generate"))
    assert "standard output" in row.split("` | ")[1]
    assert main(["world", "generate", "--seed", "3"]) == 0
    tomllib.loads(capsys.readouterr().out)  # the world's TOML, on standard output
