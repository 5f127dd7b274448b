"""The stepped vehicle: batteries drawn by the motors that use them; the water current."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_sim.vehicle.hydrostatics import floating_equilibrium
from firmware_sim.vehicle.rotation import quat_to_rotmat
from firmware_sim.vehicle.sim import VehicleSim
from firmware_sim.vehicle.state import POS, QUAT, VEL, make_input, make_state
from protocols.vocabulary import Medium
from world.world import GRAVITY_M_S2, World, dry_land


def test_hovering_draws_the_lipo_and_leaves_the_nimh(params):
    wh = math.sqrt(params.mass_kg * GRAVITY_M_S2 / (4.0 * params.lift_constant))
    sim = VehicleSim(params, dry_land(),
                     make_state(position_ned=(0.0, 0.0, -10.0), rotor_speeds=(wh,) * 4))
    u = make_input(rotors=(wh / params.rotor_speed_max_rad_s,) * 4)
    for _ in range(400):
        sim.step(u)
    assert sim.medium is Medium.AIR
    assert sim.aerial_reading.current_a == pytest.approx(41.9, abs=0.5)
    assert sim.aerial.charge_used_mah == pytest.approx(41.9 / 3.6, rel=0.02)  # 1 s at ~42 A
    assert sim.aquatic.charge_used_mah == pytest.approx(params.aquatic_avionics_current_a / 3.6,
                                                        rel=1e-6)  # its receiver only


def test_diving_draws_the_nimh(params, river):
    eq = floating_equilibrium(params, river.fluid.density_kg_m3)
    sim = VehicleSim(params, river, make_state(position_ned=(30.0, 0.0,
                                                             eq.centre_of_mass_depth_m)))
    for _ in range(1200):
        sim.step(make_input(heave=1.0))
    assert sim.medium is Medium.SUBMERGED
    assert sim.aquatic_reading.current_a > 0.5
    assert sim.aerial_reading.current_a == pytest.approx(params.aerial_avionics_current_a)


def test_a_floating_vehicle_drifts_with_the_current(params):
    current = (0.0, 0.3, 0.0)  # 0.3 m/s east
    world = World(current_ned_m_s=current)
    eq = floating_equilibrium(params, world.fluid.density_kg_m3)
    sim = VehicleSim(params, world, make_state(position_ned=(30.0, 0.0,
                                                             eq.centre_of_mass_depth_m)))
    for _ in range(400 * 20):
        sim.step(make_input())
    v_world = quat_to_rotmat(sim.state[QUAT:QUAT + 4]) @ sim.state[VEL:VEL + 3]
    # Still air on the 8 % of the hull above the water holds it back a little (0.29 m/s).
    np.testing.assert_allclose(v_world, current, atol=0.01)
    assert v_world[1] < current[1]
    assert sim.state[POS + 1] > 4.0


def test_the_demo_flies_the_whole_amphibious_cycle(params):
    from firmware_sim.scenarios import amphibious_cycle

    summary = amphibious_cycle(params)
    text = "\n".join(summary.lines)
    assert "stopped:" not in text, text
    for stage in ("AUTO: took off, flew to the river, splashed down", "AQUA_AUTO: dove to 1.",
                  "surfaced and floating", "GUIDED: took off from the water",
                  "LAND: back on the river"):
        assert stage in text, text
    assert "mission items reached: 7" in text
