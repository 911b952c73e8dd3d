"""The README is an entry point and the pages under docs/ hold together: links resolve,
and every command written in them parses with the command line as it is."""

from __future__ import annotations

import importlib.util
import re
import shlex
from pathlib import Path

import pytest

from services.cli.main import parser
from services.up.stack import STACK

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
LINK = re.compile(r"\]\(([^)\s]+)\)")


def slug(heading: str) -> str:
    """GitHub's anchor of a heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    return {slug(line.lstrip("#")) for line in page.read_text().splitlines()
            if line.startswith("#")}


def test_the_readme_is_short() -> None:
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path) -> None:
    broken = []
    for target in LINK.findall(page.read_text()):
        if re.match(r"^[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        dest = (page.parent / path).resolve() if path else page
        if not dest.exists() or anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(target)
    assert not broken, f"{page.relative_to(ROOT)}: broken links {broken}"


def is_ours(words: list[str]) -> bool:
    """``zencomp ...``, ``python -m services ...`` or ``python -m services.X ...``."""
    return words[:1] == ["zencomp"] or (words[:2] == ["python", "-m"] and len(words) > 2
                                        and words[2].split(".")[0] == "services")


def commands(page: Path) -> list[list[str]]:
    """The ``zencomp`` and ``python -m services.X`` commands of a page's shell blocks."""
    found, block = [], None
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            block = [] if block is None and line.strip() in ("```sh", "```bash") else None
            continue
        if block is not None:
            block.append(line)
            joined = "\n".join(block).replace("\\\n", " ")
            if not line.endswith("\\"):
                for part in re.split(r"&&|;|\|", joined.split("\n")[-1]):
                    words = shlex.split(part, comments=True)
                    while words and "=" in words[0] and not words[0].startswith("-"):
                        words = words[1:]  # VAR=value before the command
                    if is_ours(words):
                        found.append(words)
                block = []
    return found


def test_the_pages_hold_commands() -> None:
    assert len([c for page in PAGES for c in commands(page)]) >= 20


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_written_command_parses(page: Path) -> None:
    for words in commands(page):
        args = words[1:] if words[0] == "zencomp" else words[3:]
        if words[0] == "python" and words[2] != "services":
            module = words[2]
            assert importlib.util.find_spec(module) is not None, f"no module {module}"
            continue
        if args[:1] in (["foxglove"], []) or "--help" in args:
            continue
        try:
            parser().parse_args(args)
        except SystemExit as exc:
            pytest.fail(f"{page.relative_to(ROOT)}: `{' '.join(words)}` does not parse "
                        f"(exit {exc.code})")


def test_the_containers_page_names_every_service() -> None:
    text = (ROOT / "docs" / "containers.md").read_text()
    missing = [s.name for s in STACK if f"`{s.name}`" not in text]
    assert not missing, f"docs/containers.md does not name {missing}"
