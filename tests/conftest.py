"""Shared fixtures: default parameters and the standard worlds, compiled once."""

from __future__ import annotations

import logging
from collections.abc import Iterator

import pytest

from firmware_sim.vehicle.params import DEFAULT_PARAMS, VehicleParams
from world.world import World, WorldParams, dry_land, open_water

pytest_plugins = ["pytester"]  # tests/test_pytest_plugin.py runs small user suites


@pytest.fixture(scope="session")
def params() -> VehicleParams:
    return DEFAULT_PARAMS


@pytest.fixture(scope="session")
def river() -> World:
    return World()


@pytest.fixture(scope="session")
def land_w() -> WorldParams:
    return dry_land().compiled()


@pytest.fixture(scope="session")
def water_w() -> WorldParams:
    return open_water("fresh").compiled()


@pytest.fixture(autouse=True)
def _restore_logging() -> Iterator[None]:
    """A command's ``main`` sets the root and ``amphib-sitl`` loggers up (once per program, as
    every command line does): tests that call it in this process get them back after."""
    root, sitl = logging.getLogger(), logging.getLogger("amphib-sitl")
    saved = (list(root.handlers), root.level, list(sitl.handlers), sitl.level, sitl.propagate)
    yield
    root.handlers[:], root.level = saved[0], saved[1]
    sitl.handlers[:], sitl.level, sitl.propagate = saved[2], saved[3], saved[4]
