"""Parameters: units, validation, all-or-nothing; the amphib-sitl command line."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from firmware_sim.cli import main
from firmware_sim.vehicle.params import (
    DEFAULT_PARAMS,
    SPECS,
    ParameterError,
    build_params,
    replace,
)


def test_defaults_are_the_papers_numbers():
    p = DEFAULT_PARAMS
    assert (p.mass_kg, p.arm_length_m, p.lift_constant, p.drag_constant) == (
        0.476, 0.11, 2.980e-6, 1.140e-7)
    assert p.ixx == pytest.approx(11.52e-3, rel=1e-3)
    assert p.izz == pytest.approx(23.04e-3, rel=1e-3)
    assert 4.0 / 3.0 * math.pi * p.hull_semi_x_m * p.hull_semi_y_m * p.hull_semi_z_m == (
        pytest.approx(p.hull_volume_m3))


def test_every_parameter_has_a_unit_and_a_source():
    for spec in SPECS:
        assert spec.unit and spec.source, spec.name
        assert spec.lo <= spec.default <= spec.hi, spec.name


def test_values_with_units_are_converted():
    p = build_params({"mass_kg": "500 g", "motor_time_constant_s": "25 ms",
                      "rotor_speed_max_rad_s": "9000 rpm", "lipo_capacity_mah": "0.45 Ah"})
    assert p.mass_kg == pytest.approx(0.5)
    assert p.motor_time_constant_s == pytest.approx(0.025)
    assert p.rotor_speed_max_rad_s == pytest.approx(9000 * 2 * math.pi / 60)
    assert p.lipo_capacity_mah == pytest.approx(450.0)
    assert p.ixx == pytest.approx(2 * 0.5 * 0.11 ** 2)  # derived values follow


@pytest.mark.parametrize(("overrides", "message"), [
    ({"mass_kg": -1.0}, "parameter mass_kg: -1 kg is out of range (must be > 0 and <= 50 kg)"),
    ({"mass_kg": "-1"}, "parameter mass_kg: -1 kg is out of range (must be > 0 and <= 50 kg)"),
    ({"mass_kg": float("nan")}, "parameter mass_kg: nan is not a finite number"),
    ({"mass_kg": "nan kg"}, "parameter mass_kg: nan is not a finite number"),
    ({"mas_kg": 0.5}, "parameter mas_kg: unknown name (did you mean mass_kg?)"),
    ({"mass_kg": "3 m"}, "parameter mass_kg: unit 'm' is not a unit of kg (use 'kg', 'g')"),
    ({"mass_kg": "heavy"}, "parameter mass_kg: cannot read 'heavy' as a number with a unit"),
    ({"rotor_spin_13": 0.5}, "parameter rotor_spin_13: 0.5 must be +1 or -1"),
    ({"mass_kg": True}, "parameter mass_kg: expected a number in kg, got True"),
])
def test_bad_parameters_are_refused_with_one_line_naming_them(overrides, message):
    with pytest.raises(ParameterError) as err:
        build_params(overrides)
    assert err.value.problems == [message]


def test_every_problem_is_reported_and_nothing_is_built():
    with pytest.raises(ParameterError) as err:
        build_params({"mass_kg": -1, "arm_length_m": "2 kg", "nonsense": 1})
    assert len(err.value.problems) == 3
    # replace() validates too, and leaves the original untouched.
    with pytest.raises(ParameterError):
        replace(DEFAULT_PARAMS, mass_kg=0.0)
    assert DEFAULT_PARAMS.mass_kg == 0.476


def test_cli_refuses_bad_parameter_without_traceback(capsys):
    assert main(["model-report", "--param", "mass_kg=-2", "--param", "bogus=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "amphib-sitl: error: parameter mass_kg: -2 kg is out of range (must be > 0 and <= 50 kg)",
        "amphib-sitl: error: parameter bogus: unknown name",
    ]


def test_cli_refuses_malformed_param_and_unknown_water(capsys):
    assert main(["model-report", "--param", "mass_kg"]) == 2
    assert "expected NAME=VALUE" in capsys.readouterr().err
    assert main(["demo", "--water", "lava"]) == 2
    assert capsys.readouterr().err.strip() == (
        "amphib-sitl: error: unknown water type 'lava' (choose one of fresh, brackish, sea, oil)")


def test_model_report_json_from_the_installed_command():
    out = subprocess.run([sys.executable, "-m", "firmware_sim", "model-report", "--json"],
                         capture_output=True, text=True, check=True, timeout=120)
    report = json.loads(out.stdout)
    assert {"frame", "inputs", "rows", "extras"} <= report.keys()
    for row in report["rows"]:
        assert {"key", "equation", "quantity", "unit", "model", "paper", "agrees",
                "reason"} <= row.keys()


@pytest.mark.parametrize("module", ["gcs", "link_models"])
def test_tools_without_a_command_say_so_in_one_line_and_exit_2(module):
    out = subprocess.run([sys.executable, "-m", module], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and out.stderr.startswith("amphib-")
    assert "no command given" in out.stderr and "--help" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
