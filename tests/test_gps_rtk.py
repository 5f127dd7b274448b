"""The RTK receiver option (``amphib-sitl --gps rtk``): centimetre fixes reported as
GPS_FIX_TYPE_RTK_FIXED, the estimator trusting them accordingly, and the CLI's choice."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_sim.cli import _run_config, build_parser
from firmware_sim.estimation.estimator import EstimatorParams
from firmware_sim.sensors.gps import (
    FIX_RTK_FIXED,
    GPS_TYPES,
    RTK_GPS,
    Gps,
    UnknownGpsError,
    gps_type,
)
from firmware_sim.sensors.suite import SensorParams
from firmware_sim.vehicle.dynamics import evaluate
from firmware_sim.vehicle.params import DEFAULT_PARAMS
from firmware_sim.vehicle.state import make_state
from protocols.base import mavlink
from world.geo import DEFAULT_HOME
from world.world import dry_land


def test_rtk_fixes_are_centimetres_and_say_rtk_fixed() -> None:
    assert FIX_RTK_FIXED == mavlink.GPS_FIX_TYPE_RTK_FIXED
    w = dry_land().compiled()
    x = make_state(position_ned=(3.0, -4.0, -10.0))
    xdot, diag = evaluate(x, np.zeros(7), DEFAULT_PARAMS, w)
    antenna = np.array([3.0, -4.0, -10.0 + RTK_GPS.antenna_body_m[2]])
    errs = []
    for seed in range(400):
        s = Gps(RTK_GPS, np.random.default_rng(seed)).sample(x, xdot, diag, w, 0.0)
        assert s.fix_type == FIX_RTK_FIXED and s.has_fix
        errs.append(np.array(DEFAULT_HOME.geodetic_to_ned(s.lat_deg, s.lon_deg, s.alt_m))
                    - antenna)
    err = np.array(errs)
    assert 0.01 < RTK_GPS.cep_m < 0.025  # ~2 cm, u-blox ZED-F9P class
    assert np.mean(np.hypot(err[:, 0], err[:, 1]) < RTK_GPS.cep_m) == pytest.approx(0.5, abs=0.08)
    assert s.h_acc_m < 0.03
    # The estimator's GPS noise follows the receiver fitted.
    rtk = EstimatorParams.for_vehicle(DEFAULT_PARAMS, SensorParams(gps=RTK_GPS))
    m8 = EstimatorParams.for_vehicle(DEFAULT_PARAMS, SensorParams())
    assert rtk.gps_position_sigma_m < 0.03 < 2.0 < m8.gps_position_sigma_m


def test_gps_types_by_name() -> None:
    assert gps_type("RTK") is GPS_TYPES["rtk"] and gps_type("m8").fix_type == 3
    with pytest.raises(UnknownGpsError, match="expected one of m8, rtk"):
        gps_type("dgps")


def test_the_sitl_takes_gps_from_its_command_line() -> None:
    parser = build_parser()
    assert _run_config(parser.parse_args(["--no-zenoh"])).gps == "m8"
    assert _run_config(parser.parse_args(["--gps", "rtk", "--no-zenoh"])).gps == "rtk"
    from firmware_sim.cli import UsageError
    with pytest.raises(UsageError) as info:
        _run_config(parser.parse_args(["--gps", "dgps", "--no-zenoh"]))
    assert any(line.startswith("--gps: unknown GPS 'dgps'") for line in info.value.lines)
