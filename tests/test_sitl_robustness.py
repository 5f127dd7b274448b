"""Hostile input: random, truncated, CRC-broken and mutated frames on every port, frames for
other systems, commands with NaN and out-of-range parameters. The vehicle must ignore or refuse
them and then fly normally."""

from __future__ import annotations

import math
import random
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from firmware_sim.testing import SitlProcess
from link_models.bands import band
from protocols.base import mavlink
from protocols.hostile import mutate

FRAMES_PER_PORT = 100_000
SPEEDUP = 10.0  # the example's client beats at 1 Hz of wall time: fine at any speedup


def _valid_frames(rng: random.Random) -> list[bytes]:
    """A pool of well-formed frames the fuzzer mutates: commands with odd parameters, mission
    and parameter traffic, frames for other system ids."""
    enc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    odd = [math.nan, math.inf, -math.inf, 1e38, -1e38, 0.0, -1.0, 21196.0, 1e-45]
    msgs = []
    for _ in range(200):
        cmd = rng.choice([400, 22, 21, 20, 176, 300, 192, 178, 224, 511, 512, 520, 0, 65535,
                          rng.randrange(65536)])
        params = [rng.choice([*odd, rng.uniform(-1e6, 1e6)]) for _ in range(7)]
        target = rng.choice([0, 1, 1, 1, 2, 200])
        msgs.append(mavlink.MAVLink_command_long_message(target, rng.choice([0, 1]), cmd,
                                                         rng.randrange(256), *params))
        msgs.append(mavlink.MAVLink_command_int_message(
            target, 1, rng.randrange(20), cmd, 0, 0, *params[:4],
            rng.randrange(-2**31, 2**31), rng.randrange(-2**31, 2**31), params[6]))
    for _ in range(50):
        msgs.append(mavlink.MAVLink_mission_count_message(1, 1, rng.randrange(65536),
                                                          rng.randrange(256)))
        msgs.append(mavlink.MAVLink_mission_item_int_message(
            1, 1, rng.randrange(65536), rng.randrange(256), rng.randrange(65536), 0, 1,
            *[rng.choice(odd) for _ in range(4)], rng.randrange(-2**31, 2**31),
            rng.randrange(-2**31, 2**31), rng.choice(odd)))
        msgs.append(mavlink.MAVLink_param_set_message(1, 1, b"FS_GCS_TIMEOUT", rng.choice(odd),
                                                      rng.randrange(1, 11)))
        msgs.append(mavlink.MAVLink_set_mode_message(1, rng.randrange(256),
                                                     rng.randrange(2**32)))
        msgs.append(mavlink.MAVLink_manual_control_message(1, *[rng.randrange(-32768, 32768)
                                                                for _ in range(4)], 0))
        msgs.append(mavlink.MAVLink_timesync_message(rng.randrange(2**63), rng.randrange(2**63)))
        msgs.append(mavlink.MAVLink_request_data_stream_message(
            1, 1, rng.randrange(256), rng.randrange(65536), rng.randrange(256)))
        msgs.append(mavlink.MAVLink_rc_channels_override_message(
            1, 1, *[rng.randrange(65536) for _ in range(8)]))
        msgs.append(mavlink.MAVLink_set_position_target_global_int_message(
            0, 1, 1, rng.randrange(256), rng.randrange(65536), rng.randrange(-2**31, 2**31),
            rng.randrange(-2**31, 2**31), *[rng.choice(odd) for _ in range(9)]))
        msgs.append(mavlink.MAVLink_mission_request_list_message(1, 1, rng.randrange(256)))
        msgs.append(mavlink.MAVLink_mission_request_int_message(1, 1, rng.randrange(65536),
                                                                rng.randrange(256)))
        msgs.append(mavlink.MAVLink_mission_clear_all_message(1, 1, rng.randrange(256)))
        msgs.append(mavlink.MAVLink_mission_set_current_message(1, 1, rng.randrange(65536)))
        msgs.append(mavlink.MAVLink_param_request_list_message(1, 1))
        msgs.append(mavlink.MAVLink_param_request_read_message(1, 1, b"BATT_CAPACITY",
                                                               rng.randrange(-1, 300)))
        msgs.append(mavlink.MAVLink_heartbeat_message(rng.randrange(256), rng.randrange(256),
                                                      rng.randrange(256), rng.randrange(2**32),
                                                      rng.randrange(256), 3))
    return [bytes(m.pack(enc)) for m in msgs]


@pytest.mark.timeout(600)
def test_fuzzed_ports_then_a_normal_mission(tmp_path):
    """100,000 random and mutated frames to each port; the vehicle neither crashes nor stalls,
    and then the plain pymavlink example flies its mission through the wired port."""
    rng = random.Random(7)
    pool = _valid_frames(rng)
    args = ("--param", "lipo_capacity_mah=3000")  # a mission longer than the paper's pack
    with SitlProcess(tmp_path / "state", speedup=SPEEDUP, extra_args=args) as sitl:
        targets = [sitl.vehicle_address(link) for link in ("2g4", "40m", "wired")]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for i in range(FRAMES_PER_PORT):
                frame = rng.choice(pool)
                datagram = frame if i % 5 == 0 else mutate(frame, rng)
                for addr in targets:
                    s.sendto(datagram, addr)
                if i % 1000 == 0:
                    time.sleep(0.002)  # let the vehicle's sockets drain now and then
        assert sitl.proc is not None and sitl.proc.poll() is None, sitl.log_lines[-5:]
        # Fuzz still waits in the vehicle's socket buffers and the radios' queues (a random
        # DO_SET_MODE LAND among it) after the last send: let it drain, i.e. until the vehicle
        # has said nothing about it for a while, then at least a radio buffer's airtime more.
        drain_s = max(band(b).airtime_s(band(b).queue_bytes) + band(b).latency_s
                      for b in ("2g4", "40m"))
        deadline = time.monotonic() + 30.0
        seen = len(sitl.log_lines)
        quiet_since = time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - quiet_since < 1.5:
            time.sleep(0.1)
            if len(sitl.log_lines) != seen:
                seen, quiet_since = len(sitl.log_lines), time.monotonic()
        time.sleep(drain_s / SPEEDUP)
        script = Path(__file__).parents[1] / "examples" / "pymavlink_mission.py"
        out = subprocess.run([sys.executable, str(script),
                              f"udpin:127.0.0.1:{sitl.ground_port('wired')}"],
                             capture_output=True, text=True, timeout=300)
        log = "\n".join(sitl.log_lines[-30:])
        assert out.returncode == 0, out.stdout + out.stderr + log
        assert "landed" in out.stdout
    assert not any("Traceback" in line or "internal error" in line
                   for line in sitl.log_lines), log
