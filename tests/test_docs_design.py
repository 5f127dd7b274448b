"""docs/design.md states the contracts as the code has them: ports, ids, modes, medium values,
zenoh keys and exit codes, each read from the page and compared with the code."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from firmware_sim.autopilot.modes import MODES, WATER
from firmware_sim.sitl.vehicle import COMPONENT_ID, SitlConfig
from gcs import instance_links
from gcs.station import GCS_COMPID, GCS_SYSID
from link_models import zenoh_session as zs
from link_models.faults import FAULT_DIRECTIONS, FAULT_KINDS
from protocols import console
from protocols.modes import Mode
from protocols.vocabulary import MEDIUM_NAMES

PAGE = (Path(__file__).resolve().parent.parent / "docs" / "design.md").read_text("utf-8")


def section(title: str) -> str:
    body = PAGE.split(f"\n## {title}\n", 1)[1]
    return body.split("\n## ", 1)[0]


def table_rows(text: str) -> list[list[str]]:
    rows = []
    for line in text.splitlines():
        if line.startswith("|") and not re.match(r"^\|\s*-", line):
            rows.append([c.strip() for c in line.strip().strip("|").split("|")])
    return rows[1:]  # the header out


def test_the_port_table_is_the_vehicles_and_the_ground_stations():
    rows = {r[0].strip("`"): r[1] for r in table_rows(section("Ports"))}
    assert set(rows) == {"2g4", "40m", "wired"}
    for instance in (0, 1, 7):
        ground = instance_links(instance)
        for link, cell in rows.items():
            base, step = re.fullmatch(r"127\.0\.0\.1:\((\d+) \+ (10·)?I\)", cell).groups()
            port = int(base) + (10 if step else 1) * instance
            assert SitlConfig(instance=instance).ground_address(link).port == port, link
            assert ground[link] == f"udpin:127.0.0.1:{port}", link
    assert zs.instance_endpoint(3) == "tcp/127.0.0.1:7453"
    assert "`tcp/127.0.0.1:(7450 + I)`" in section("Ports")


def test_the_ids_are_the_codes():
    rows = table_rows(section("Identifiers"))
    vehicle, station = rows
    assert "default 1 + I" in vehicle[1] and vehicle[2].startswith(f"{COMPONENT_ID} ")
    assert SitlConfig().sysid == 1
    assert station[1] == str(GCS_SYSID) and station[2].startswith(f"{GCS_COMPID} ")


def test_every_mode_is_in_the_table_with_its_number_family_and_arming():
    rows = table_rows(section("Flight modes"))
    table = {int(r[0]): r[1:] for r in rows}
    assert set(table) == {int(m) for m in Mode}
    for mode in Mode:
        name, family, armable, _ = table[int(mode)]
        info = MODES[mode]
        assert name == mode.name
        assert family == ("aquatic" if info.family == WATER else "aerial"), mode.name
        assert armable == ("yes" if info.armable else "no"), mode.name


def test_the_medium_values_are_the_codes():
    rows = table_rows(section("Medium"))
    assert {int(r[0]): r[1] for r in rows} == MEDIUM_NAMES


@pytest.mark.parametrize("key", [zs.truth_key("<sysid>"), zs.alive_key("<sysid>"),
                                 zs.link_state_key("<sysid>", "<band>"),
                                 zs.fault_key("<sysid>", "<band>"),
                                 zs.gcs_state_key("<sysid>")])
def test_every_zenoh_key_is_in_the_table(key: str):
    keys = [r[0].strip("`") for r in table_rows(section("Simulation plane"))]
    assert key in keys


def test_the_fault_kinds_and_directions_are_the_codes():
    text = section("Simulation plane")
    for word in (*FAULT_KINDS, *FAULT_DIRECTIONS):
        assert f"`{word}`" in text, word


def test_the_exit_codes_are_the_consoles():
    rows = {int(r[0]): r[1] for r in table_rows(section("Command lines"))
            if r[0].isdigit()}
    assert set(rows) == {console.EXIT_OK, console.EXIT_FAILED, console.EXIT_USAGE}
    assert "failed" in rows[console.EXIT_FAILED] and "usage" in rows[console.EXIT_USAGE]
