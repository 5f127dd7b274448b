"""Shared fixtures: default parameters and the standard worlds, compiled once."""

from __future__ import annotations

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
