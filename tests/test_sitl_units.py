"""Small parts of the SITL process: pacing, the port table, signing."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from firmware_sim.sitl.pacing import Pacer
from firmware_sim.sitl.vehicle import SitlConfig
from firmware_sim.testing import SitlProcess


def test_pacer_sleeps_to_the_speedup_and_reports_a_lag_once():
    pacer = Pacer(speedup=10.0, wall_start=100.0, window_s=3.0)
    assert pacer.wait_s(sim_time_s=10.0, wall_now=100.5) == pytest.approx(0.5)
    assert pacer.check(sim_time_s=10.0, wall_now=100.5) is None  # on time
    lag = pacer.check(sim_time_s=10.0, wall_now=103.0)  # 3 s wall = 30 s sim due, 10 done
    assert lag is not None and lag.behind_s == pytest.approx(20.0)
    assert lag.achieved_speedup == pytest.approx(10.0 / 3.0)
    assert pacer.check(sim_time_s=10.5, wall_now=103.5) is None  # the schedule restarted
    assert Pacer(math.inf, 0.0).wait_s(1e6, 0.0) == 0.0
    with pytest.raises(ValueError):
        Pacer(0.0, 0.0)


def test_instance_shifts_every_ground_port():
    for instance in (0, 1, 7):
        cfg = SitlConfig(instance=instance, gcs_host="127.0.0.1")
        assert cfg.ground_address("2g4").port == 14550 + 10 * instance
        assert cfg.ground_address("40m").port == 14551 + 10 * instance
        assert cfg.ground_address("wired").port == 14540 + instance


KEY = bytes(range(32))


def _signed(port: int, key: bytes | None) -> mavutil.mavfile:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                      source_component=190)
    if key is not None:
        conn.setup_signing(key, sign_outgoing=True)
    return conn


def test_signing_key_signs_telemetry_and_refuses_unsigned_commands(tmp_path):
    with SitlProcess(tmp_path / "s", extra_args=("--signing-key", KEY.hex())) as sitl:
        port = sitl.ground_port("wired")
        unsigned = _signed(port, None)
        hb = unsigned.wait_heartbeat(timeout=30)
        assert hb is not None and hb.get_header().incompat_flags & 0x01  # signed frames
        unsigned.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
        assert unsigned.recv_match(type="COMMAND_ACK", blocking=True, timeout=3) is None
        unsigned.close()
        signed = _signed(port, KEY)
        assert signed.wait_heartbeat(timeout=30) is not None
        deadline = time.monotonic() + 10
        ack = None
        while ack is None and time.monotonic() < deadline:
            signed.mav.command_long_send(1, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
            ack = signed.recv_match(type="COMMAND_ACK", blocking=True, timeout=1)
        assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_UNSUPPORTED
        signed.close()
