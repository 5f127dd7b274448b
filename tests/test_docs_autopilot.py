"""docs/autopilot.md shows the mode machine's transition table and the failsafes' priority
and actions as the code has them: each table is rendered from the code and compared with the
page's, row by row."""

from __future__ import annotations

import re
from pathlib import Path

from firmware_sim.autopilot import failsafes, mode_machine
from firmware_sim.autopilot.failsafes import PRIORITY
from firmware_sim.autopilot.mode_machine import Trigger

PAGE = (Path(__file__).resolve().parent.parent / "docs" / "autopilot.md").read_text("utf-8")


def subsection(title: str) -> str:
    body = PAGE.split(f"\n### {title}\n", 1)[1]
    return re.split(r"\n##+ ", body, maxsplit=1)[0]


def table_lines(text: str) -> list[str]:
    return [line for line in text.splitlines() if line.startswith("|")]


def test_the_transition_table_is_the_codes():
    page = table_lines(subsection("Transitions"))
    code = mode_machine.markdown_table().splitlines()
    assert page == code
    assert [row.split(" | ")[0].lstrip("| ") for row in page[2:]] == [t.value for t in Trigger]


def test_the_failsafe_priority_table_is_the_codes():
    page = table_lines(subsection("Priority and actions"))
    assert page == failsafes.markdown_table().splitlines()
    kinds = [re.search(r"`(\w+)`", row).group(1) for row in page[2:]]
    assert kinds == [fs.value for fs in PRIORITY]


def test_every_failsafe_kind_is_described_on_the_page():
    section = PAGE.split("\n## Failsafes\n", 1)[1].split("\n## ", 1)[0]
    for fs in PRIORITY:
        assert f"`{fs.value}`" in section, fs
