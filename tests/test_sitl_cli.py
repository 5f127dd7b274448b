"""``amphib-sitl`` as a user starts it: options, errors, persistence across restarts."""

from __future__ import annotations

import math
import socket
import subprocess
import sys
import time

import pytest
from pymavlink import mavutil

from firmware_sim import cli
from firmware_sim.testing import SitlProcess, free_udp_port


def run_cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "firmware_sim", *args], capture_output=True,
                          text=True, timeout=timeout)




@pytest.mark.parametrize(("args", "message"), [
    (["--home", "91,0,0,0"], "--home"),
    (["--home", "51.7,-1.2,56"], "--home"),
    (["--speedup", "-2"], "--speedup '-2': must be a number > 0, or max"),
    (["--water", "lava"], "unknown water type 'lava'"),
    (["--signing-key", "abc"], "--signing-key: must be 64 hexadecimal digits"),
    (["--out", "3g=127.0.0.1:1"], "expected LINK=HOST:PORT"),
    (["--param", "mass_kg=-1"], "parameter mass_kg: -1 kg is out of range"),
])
def test_bad_options_are_one_clear_line_and_exit_2(args, message, _restore_logging,
                                                   capsys: pytest.CaptureFixture[str]):
    # main(argv) in this process, as the entry point calls it (the processes below run the
    # real command): nothing starts, so nothing is left running here.
    code = cli.main(["--no-zenoh", *args, "--duration", "1"])
    out, err = capsys.readouterr()
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], err
    assert "Traceback" not in err and out == ""


def test_a_port_already_in_use_is_one_clear_line():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        out = run_cli("--bind", f"wired=127.0.0.1:{port}", "--duration", "1",
                      *(a for link in ("2g4", "40m", "wired")
                        for a in ("--out", f"{link}=127.0.0.1:{free_udp_port()}")))
    assert out.returncode == 2
    assert out.stderr.strip() == f"amphib-sitl: error: wired: 127.0.0.1:{port} is already in use"


def test_runs_for_a_duration_and_reports_its_ports():
    ports = {link: free_udp_port() for link in ("2g4", "40m", "wired")}
    args = [a for link, p in ports.items() for a in ("--out", f"{link}=127.0.0.1:{p}")]
    out = run_cli(*args, "--speedup", "max", "--duration", "5")
    assert out.returncode == 0, out.stderr
    first = out.stderr.splitlines()[0]
    for link, port in ports.items():
        assert f"{link} 127.0.0.1:" in first and f"-> 127.0.0.1:{port}" in first


def _connect(sitl: SitlProcess) -> mavutil.mavfile:
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('wired')}",
                                      source_system=255, source_component=190)
    assert conn.wait_heartbeat(timeout=30) is not None
    return conn


def _param(conn, name: str, timeout: float = 10.0) -> float:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        conn.mav.param_request_read_send(conn.target_system, conn.target_component,
                                         name.encode(), -1)
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is not None and msg.param_id == name:
            return msg.param_value
    raise TimeoutError(name)


def test_parameters_survive_a_restart_and_wipe_resets_them(tmp_path):
    state = tmp_path / "state"
    with SitlProcess(state, speedup=2.0) as sitl:
        conn = _connect(sitl)
        default = _param(conn, "FS_GCS_TIMEOUT")
        conn.mav.param_set_send(conn.target_system, conn.target_component, b"FS_GCS_TIMEOUT",
                                default + 3.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        echoed = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=10)
        assert echoed is not None and echoed.param_value == pytest.approx(default + 3.0)
        conn.close()
    assert (state / "params.json").exists()
    with SitlProcess(state, speedup=2.0) as sitl:
        conn = _connect(sitl)
        assert _param(conn, "FS_GCS_TIMEOUT") == pytest.approx(default + 3.0)
        conn.close()
    with SitlProcess(state, speedup=2.0, extra_args=("--wipe",)) as sitl:
        conn = _connect(sitl)
        assert _param(conn, "FS_GCS_TIMEOUT") == pytest.approx(default)
        conn.close()


def test_home_sysid_and_water_reach_the_telemetry(tmp_path):
    """A vehicle started at a given home, as system 7, on sea water: its position is home, its
    frames come from system 7, and the water pressure sensor reads the sea's density once the
    vehicle floats (checked through SCALED_PRESSURE2 at rest on land: one atmosphere)."""
    args = ("--home", "-33.8570,151.2150,0,90", "--water", "sea")
    with SitlProcess(tmp_path / "s", sysid=7, extra_args=args) as sitl:
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{sitl.ground_port('wired')}",
                                          source_system=255, source_component=190)
        hb = conn.wait_heartbeat(timeout=30)
        assert hb is not None and hb.get_srcSystem() == 7
        pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=10)
        assert pos.lat / 1e7 == pytest.approx(-33.8570, abs=5e-5)  # within ~5 m (GPS noise)
        assert pos.lon / 1e7 == pytest.approx(151.2150, abs=6e-5)
        att = conn.recv_match(type="ATTITUDE", blocking=True, timeout=10)
        assert att.yaw == pytest.approx(math.pi / 2, abs=0.1)  # facing the home heading, east
        press = conn.recv_match(type="SCALED_PRESSURE2", blocking=True, timeout=10)
        assert press.press_abs == pytest.approx(1013.25, abs=1.0)
        conn.close()
