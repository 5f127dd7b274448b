"""The project explains itself: no file sends the reader outside the repository, every link in
the README and the docs lands on a file (and heading) that exists, and no command line's help
points at a document that is not shipped."""

from __future__ import annotations

import argparse
import re
import subprocess
import unicodedata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
# Spelled in pieces so that this file does not mention them itself.
MISSING_BRIEF = "DESIGN" + ".md"
SHARED_DIR = ".." + "/shared"
FORBIDDEN = (MISSING_BRIEF, SHARED_DIR)

_LINK = re.compile(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
_FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_HEADING = re.compile(r"^(#{1,6})\s+(.+?)\s*#*\s*$", re.M)


def tracked_files() -> list[Path]:
    """The files git tracks (what a clone holds); the whole tree, .venv and caches aside, when
    this is not a git checkout."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True,
                             check=True).stdout.decode()
        return [ROOT / p for p in out.split("\0") if p]
    except (OSError, subprocess.CalledProcessError):
        skip = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache", "demo-out"}
        return [p for p in ROOT.rglob("*")
                if p.is_file() and not skip.intersection(p.relative_to(ROOT).parts)]


def text_of(path: Path) -> str | None:
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if b"\0" in data[:4096]:
        return None  # binary
    return data.decode("utf-8", errors="replace")


def doc_pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def prose(markdown: str) -> str:
    """``markdown`` without its code blocks and inline code, where a bracket is not a link."""
    return _INLINE_CODE.sub("", _FENCE.sub("", markdown))


def links(markdown: str) -> list[str]:
    return _LINK.findall(prose(markdown))


def slug(heading: str) -> str:
    """GitHub's anchor for a heading: markup dropped, lower case, punctuation other than
    ``-`` and ``_`` removed, each space a hyphen."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link: its text
    text = text.replace("`", "").lower()
    kept = []
    for ch in text:
        cat = unicodedata.category(ch)
        if ch in "-_ " or cat[0] in "LN" or cat == "Mn":
            kept.append(ch)
    return "".join(kept).replace(" ", "-")


def anchors(markdown: str) -> set[str]:
    seen: dict[str, int] = {}
    out: set[str] = set()
    for _, title in _HEADING.findall(_FENCE.sub("", markdown)):
        base = slug(title)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def is_external(target: str) -> bool:
    return bool(re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I))  # https:, mailto:, ...


def test_no_tracked_file_mentions_a_document_outside_the_repository():
    offenders = []
    for path in tracked_files():
        text = text_of(path)
        if text is None:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            for word in FORBIDDEN:
                if word in line:
                    offenders.append(f"{path.relative_to(ROOT)}:{number}: {word}")
    assert not offenders, "references to files outside the repository:\n" + "\n".join(offenders)


def test_no_markdown_link_leaves_the_repository():
    offenders = []
    for path in tracked_files():
        if path.suffix != ".md" or (text := text_of(path)) is None:
            continue
        for target in links(text):
            if is_external(target) or target.startswith("#"):
                continue
            resolved = (path.parent / target.split("#", 1)[0]).resolve()
            if not resolved.is_relative_to(ROOT):
                offenders.append(f"{path.relative_to(ROOT)}: {target}")
    assert not offenders, "links that leave the repository:\n" + "\n".join(offenders)


@pytest.mark.parametrize("page", doc_pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(page: Path):
    problems = []
    for target in links(page.read_text(encoding="utf-8")):
        if is_external(target):
            continue
        file_part, _, anchor = target.partition("#")
        dest = page if not file_part else (page.parent / file_part).resolve()
        if not dest.exists():
            problems.append(f"{target}: no such file")
            continue
        if anchor and dest.suffix == ".md" and anchor not in anchors(dest.read_text("utf-8")):
            problems.append(f"{target}: no heading #{anchor} in {dest.relative_to(ROOT)}")
    assert not problems, f"{page.relative_to(ROOT)}:\n" + "\n".join(problems)


def test_the_design_page_has_the_sections_the_code_points_at():
    """The code says "docs/design.md, Ports" and so on: those headings exist."""
    text = (ROOT / "docs" / "design.md").read_text(encoding="utf-8")
    want = {"ports", "identifiers", "flight-modes", "medium", "batteries", "units-and-frames",
            "simulation-plane", "file-formats", "command-lines", "benchmarks", "principles"}
    assert want <= anchors(text), sorted(want - anchors(text))
    cited = set()
    for path in tracked_files():
        if path.suffix == ".py" and (src := text_of(path)) is not None:
            cited.update(re.findall(r"docs/design\.md, ([A-Z][a-z]+(?: [a-z]+)*)", src))
    missing = {c for c in cited if slug(c) not in anchors(text)}
    assert not missing, f"the code cites sections docs/design.md lacks: {sorted(missing)}"


def _parsers() -> list[tuple[str, argparse.ArgumentParser]]:
    from firmware_sim import cli as sitl_cli
    from gcs import cli as gcs_cli
    from link_models import cli as link_cli
    from missions import __main__ as missions_main

    missions_parser = getattr(missions_main, "build_parser", None) or missions_main._parser
    return [("amphib-sitl", sitl_cli.build_parser()), ("amphib-gcs", gcs_cli.build_parser()),
            ("amphib-link", link_cli.build_parser()), ("python -m missions", missions_parser())]


def _walk(name: str, parser: argparse.ArgumentParser):
    yield name, parser.format_help()
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub, subparser in action.choices.items():
                yield from _walk(f"{name} {sub}", subparser)


def test_no_command_line_help_points_outside_the_repository(capsys):
    helps = [h for name, parser in _parsers() for h in _walk(name, parser)]
    names = {name for name, _ in helps}
    # Every command and subcommand is seen, so the check covers what a user can type.
    assert {"amphib-sitl model-report", "amphib-gcs fly", "amphib-gcs plot",
            "amphib-link fault", "python -m missions convert"} <= names
    from gcs.plot import plot_main

    try:  # `amphib-gcs plot` hands over to a parser of its own
        code = plot_main(["--help"])
    except SystemExit as done:
        code = done.code
    assert code in (0, None)
    helps.append(("amphib-gcs plot (plot_main)", capsys.readouterr().out))
    bad = [f"{name}: {word}" for name, text in helps for word in FORBIDDEN if word in text]
    assert not bad, "command-line help sends the reader outside the repository:\n" + \
        "\n".join(bad)
    assert all(text.strip() for _, text in helps)
