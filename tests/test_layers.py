"""The layers (docs/design.md, Layers): what the plan tools know of the vehicle without the
firmware, and that it is what the firmware says.

- ``missions.performance.DEFAULT`` equals ``firmware_sim.performance()``: a change of the
  guidance, the battery model or a parameter default fails here, not silently in an estimate;
- the plan tools' thruster load is the firmware battery model's;
- another vehicle's performance (``use``) is what the estimate then reads;
- ``missions`` and ``world`` run without importing the firmware.
"""

from __future__ import annotations

import dataclasses
import math
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

import firmware_sim
from firmware_sim.vehicle.battery import aquatic_motor_power_w
from firmware_sim.vehicle.params import DEFAULT_PARAMS
from missions import performance
from missions.estimate import aquatic_model, battery_model
from world.fluids import FLUIDS


def _same(a: Any, b: Any, where: str) -> None:
    """Equal, floats to 1e-12 relative (the battery runs the same steps, in another process
    possibly on another libm)."""
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            _same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float):
        assert isinstance(b, float) and math.isclose(a, b, rel_tol=1e-12, abs_tol=1e-15), \
            f"{where}: missions has {a!r}, the firmware {b!r}"
    else:
        assert a == b, f"{where}: missions has {a!r}, the firmware {b!r}"


def test_the_default_performance_is_the_firmwares():
    _same(performance.DEFAULT, firmware_sim.performance(), "performance")


def test_a_changed_guidance_constant_is_caught():
    changed = dataclasses.replace(firmware_sim.performance(), slow_radius_m=2.5)
    with pytest.raises(AssertionError, match="slow_radius_m"):
        _same(performance.DEFAULT, changed, "performance")


def test_the_default_covers_every_fluid_preset():
    assert [f.fluid for f in performance.DEFAULT.fluids] == list(FLUIDS)


@pytest.mark.parametrize("fluid", sorted(FLUIDS))
def test_the_thruster_load_is_the_battery_models(fluid):
    rng = np.random.default_rng(sum(map(ord, fluid)))
    density = FLUIDS[fluid].density_kg_m3
    for _ in range(50):
        thrusts = rng.uniform(-2.0, 2.0, 3)
        wetness = rng.choice([0.0, 1.0, rng.uniform(0.0, 1.0)], 3)
        ours = performance.thruster_power_w(performance.DEFAULT, thrusts, wetness, density)
        theirs = aquatic_motor_power_w(thrusts, wetness, density, DEFAULT_PARAMS)
        assert math.isclose(ours, theirs, rel_tol=1e-12, abs_tol=1e-15)


def test_another_vehicles_performance_is_what_the_estimate_reads():
    before, dive = battery_model(), aquatic_model("fresh").dive_max_m_s
    longer = dataclasses.replace(performance.DEFAULT,
                                 hover_duration_s=2.0 * performance.DEFAULT.hover_duration_s,
                                 heave_thrust_max_n=2.0)
    performance.use(longer)
    try:
        assert battery_model().aerial_endurance_s == 2.0 * before.aerial_endurance_s
        assert aquatic_model("fresh").dive_max_m_s > dive
    finally:
        performance.use(performance.DEFAULT)
    assert battery_model() == before and aquatic_model("fresh").dive_max_m_s == dive


def test_missions_and_world_run_without_the_firmware():
    code = ("import sys\n"
            "import missions, missions.check, missions.estimate, missions.predict, world.site\n"
            "from missions.estimate import battery_model\n"
            "battery_model()\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] == 'firmware_sim'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=120, check=True)
    assert out.stdout.strip() == "[]"
