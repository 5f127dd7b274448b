"""Authentication and access control on the simulation plane (issue 12): off loopback
``amphib-sitl`` refuses to start without credentials; with ``--zenoh-users`` (forced on here,
on 127.0.0.1) only those users get in, and only the operators may use the fault queryables;
``amphib-link``, the ground station's publisher and the pytest plugin log in with the same
credentials; TLS through ``--zenoh-config`` (certificates made with openssl at test time).

Everything binds and connects to 127.0.0.1 only: the names off loopback are checked by the
command line, which refuses before opening anything."""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from firmware_sim.cli import UsageError, config_from_argv
from firmware_sim.testing import SitlProcess, free_tcp_port
from link_models.zenoh_session import (
    FaultClient,
    NoSitlError,
    PlaneAuth,
    PlaneConfigError,
    fault_key,
    gcs_state_key,
    is_loopback_endpoint,
    open_session,
    truth_key,
    wait_for_peer,
)

USERS = {"op": "op-secret", "obs": "obs-secret"}


@pytest.fixture(scope="module")
def secrets(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("secrets")
    (d / "users.txt").write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    for user, password in USERS.items():
        (d / f"{user}.pw").write_text(password + "\n")
    (d / "wrong.pw").write_text("not-it\n")
    return d


def login(user: str, password: str | None = None) -> PlaneAuth:
    return PlaneAuth(user=user, password=USERS[user] if password is None else password)


# -- the refusal, without starting anything --------------------------------------------------
@pytest.mark.parametrize(("endpoint", "loopback"), [
    ("tcp/127.0.0.1:7450", True), ("tcp/127.8.9.10:7450", True), ("tcp/localhost:7450", True),
    ("tls/[::1]:7450", True), ("udp/127.0.0.1:7450#iface=lo", True),
    ("unixsock-stream/tmp/amphib.sock", True),
    ("tcp/0.0.0.0:7450", False), ("tcp/[::]:7450", False), ("tcp/192.168.1.20:7450", False),
    ("tcp/sitl.example.org:7450", False), ("serial//dev/ttyUSB0", False),
])
def test_what_counts_as_loopback(endpoint: str, loopback: bool) -> None:
    assert is_loopback_endpoint(endpoint) is loopback


def _problems(argv: list[str]) -> list[str]:
    with pytest.raises(UsageError) as err:
        config_from_argv(argv)
    return err.value.lines


def test_off_loopback_needs_credentials_and_nothing_is_opened(secrets: Path) -> None:
    port = free_tcp_port()
    (line,) = _problems(["--zenoh-listen", f"tcp/0.0.0.0:{port}"])
    assert "is not loopback" in line and "--zenoh-users" in line
    (line,) = _problems(["--zenoh-connect", "tcp/192.0.2.7:7447"])
    assert "is not loopback" in line and "--zenoh-password-file" in line
    # With them, the configuration is accepted (config_from_argv opens nothing).
    config = config_from_argv(["--zenoh-listen", f"tcp/0.0.0.0:{port}",
                               "--zenoh-users", str(secrets / "users.txt")])
    assert config.zenoh_auth is not None and config.zenoh_auth.users_file is not None
    config = config_from_argv(["--zenoh-connect", "tcp/192.0.2.7:7447", "--zenoh-user", "op",
                               "--zenoh-password-file", str(secrets / "op.pw")])
    assert config.zenoh_auth is not None and config.zenoh_auth.password == USERS["op"]
    # On loopback the plane stays open, as before.
    assert config_from_argv(["--zenoh-listen", f"tcp/127.0.0.1:{port}"]).zenoh_auth is None


@pytest.mark.parametrize(("extra", "reason"), [
    (["--zenoh-operator", "op"], "--zenoh-operator needs --zenoh-users"),
    (["--zenoh-users", "USERS", "--zenoh-operator", "mallory"], "not a user of --zenoh-users"),
    (["--zenoh-users", "/nonexistent/users.txt"], "cannot read it"),
    (["--zenoh-user", "op"], "go together"),
    (["--zenoh-user", "op", "--zenoh-password-file", "/nonexistent"], "cannot read it"),
    (["--zenoh-user", "a:b", "--zenoh-password-file", "OP_PW"], "no ':' or spaces"),
    (["--zenoh-config", "/nonexistent.json5"], "no such file"),
    (["--no-zenoh", "--zenoh-users", "USERS"], "cannot be combined with --zenoh-users"),
])
def test_credential_mistakes_are_one_line(secrets: Path, extra: list[str],
                                          reason: str) -> None:
    argv = [a.replace("USERS", str(secrets / "users.txt")).replace("OP_PW",
                                                                   str(secrets / "op.pw"))
            for a in extra]
    (line,) = _problems(argv)
    assert reason in line


def test_a_bad_users_file_and_a_bad_config_file(secrets: Path, tmp_path: Path) -> None:
    bad = tmp_path / "bad.txt"
    bad.write_text("op-without-password\n")
    (line,) = _problems(["--zenoh-users", str(bad)])
    assert "line 1 is not user:password" in line
    conf = tmp_path / "bad.json5"
    conf.write_text("{ transport: { bogus_key: 1 } }")
    (line,) = _problems(["--zenoh-config", str(conf)])
    assert line.startswith(f"--zenoh-config {conf}:")


def test_the_command_exits_2_with_one_line_for_a_listener_off_loopback() -> None:
    port = free_tcp_port()
    r = subprocess.run([sys.executable, "-m", "firmware_sim", "--zenoh-listen",
                        f"tcp/0.0.0.0:{port}", "--duration", "1"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("amphib-sitl: error: --zenoh-listen") and "Traceback" not in r.stderr
    assert "sysid" not in r.stderr  # it never started


# -- an authenticated SITL on 127.0.0.1 ------------------------------------------------------
@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory, secrets: Path) -> Iterator[SitlProcess]:
    args = ("--zenoh-users", str(secrets / "users.txt"), "--zenoh-operator", "op")
    with SitlProcess(tmp_path_factory.mktemp("secure"), speedup=5.0, extra_args=args,
                     zenoh_auth=login("op")) as proc:
        yield proc


def _open(sitl: SitlProcess, auth: PlaneAuth | None) -> tuple[zenoh.Session, bool]:
    session = open_session(connect=[sitl.zenoh_endpoint], auth=auth)
    return session, wait_for_peer(session, 2.0)


def _truth_count(session: zenoh.Session, sysid: int, seconds: float) -> int:
    got: list[int] = []
    sub = session.declare_subscriber(truth_key(sysid), lambda _s: got.append(1))
    time.sleep(seconds)
    sub.undeclare()
    return len(got)


@pytest.mark.parametrize("auth", [None, PlaneAuth(user="op", password="wrong"),
                                  PlaneAuth(user="eve", password="op-secret")])
def test_without_the_password_nothing_gets_in(sitl: SitlProcess,
                                              auth: PlaneAuth | None) -> None:
    session, connected = _open(sitl, auth)
    try:
        assert not connected
        assert _truth_count(session, sitl.sysid, 0.3) == 0
        with pytest.raises(NoSitlError):
            FaultClient(session, sitl.sysid, timeout_s=0.5).list("2g4")
    finally:
        session.close()
    assert sitl.proc is not None and sitl.proc.poll() is None


def test_the_operator_injects_lists_and_clears(sitl: SitlProcess) -> None:
    session, connected = _open(sitl, login("op"))
    try:
        assert connected and _truth_count(session, sitl.sysid, 0.5) > 3
        faults = FaultClient(session, sitl.sysid)
        reply = faults.inject("40m", {"kind": "blackout", "duration_s": 30})
        assert [f["kind"] for f in reply["active"]] == ["blackout"]
        both = faults.query(f"amphib/{sitl.sysid}/link/*/fault", {"op": "list"})
        assert sorted(r["band"] for r in both) == ["2g4", "40m"]
        assert faults.clear("40m")["removed"] == 1
    finally:
        session.close()


def test_an_observer_reads_the_plane_but_may_not_touch_faults(sitl: SitlProcess) -> None:
    operator, _ = _open(sitl, login("op"))
    observer, connected = _open(sitl, login("obs"))
    try:
        assert connected
        assert _truth_count(observer, sitl.sysid, 0.5) > 3  # truth: allowed
        alive = [str(r.ok.key_expr) for r in
                 observer.liveliness().get("amphib/*/alive", timeout=2) if r.ok]
        assert alive == [f"amphib/{sitl.sysid}/alive"]
        with pytest.raises(NoSitlError):  # faults: the query never reaches the SITL
            FaultClient(observer, sitl.sysid, timeout_s=0.5).inject("2g4", {"kind": "blackout"})
        assert FaultClient(operator, sitl.sysid).list("2g4")["active"] == []
        # Nor may it pose as the SITL: its queryable and its truth do not reach the operator.
        spoof = observer.declare_queryable(fault_key(sitl.sysid, "2g4"),
                                           lambda q: q.reply(q.key_expr, b'{"ok": true}'))
        seen: list[bytes] = []
        sub = operator.declare_subscriber(truth_key(sitl.sysid),
                                          lambda s: seen.append(s.payload.to_bytes()))
        for _ in range(5):
            observer.put(truth_key(sitl.sysid), b"spoofed truth")
            time.sleep(0.05)
        replies = FaultClient(operator, sitl.sysid).query(fault_key(sitl.sysid, "2g4"),
                                                          {"op": "list"})
        assert len(replies) == 1 and replies[0]["sysid"] == sitl.sysid and "link" in replies[0]
        sub.undeclare()
        spoof.undeclare()
        assert seen and b"spoofed truth" not in seen
    finally:
        observer.close()
        operator.close()


def test_the_ground_station_publishes_its_state_with_a_login(sitl: SitlProcess,
                                                             secrets: Path,
                                                             caplog: pytest.LogCaptureFixture
                                                             ) -> None:
    from gcs.cli import _StatePublisher

    def args(user: str | None) -> argparse.Namespace:
        return argparse.Namespace(no_zenoh=False, zenoh_connect=[sitl.zenoh_endpoint],
                                  zenoh_user=user, zenoh_config=None, instance=0,
                                  zenoh_password_file=None if user is None
                                  else str(secrets / f"{user}.pw"))

    assert _StatePublisher.maybe(args(None)) is None  # no login: not published, said why
    assert "not published" in caplog.text  # a logging warning (stderr from the command line)
    operator, _ = _open(sitl, login("op"))
    got = threading.Event()
    sub = operator.declare_subscriber(gcs_state_key(sitl.sysid), lambda _s: got.set())
    publisher = _StatePublisher.maybe(args("obs"))  # an observer may publish the GCS state
    try:
        assert publisher is not None
        for _ in range(40):
            publisher.session.put(gcs_state_key(sitl.sysid), json.dumps({"event": "test"}))
            if got.wait(0.05):
                break
        assert got.is_set()
    finally:
        if publisher is not None:
            publisher.close()
        sub.undeclare()
        operator.close()


def _link(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "link_models", *args], capture_output=True,
                          text=True, timeout=60, check=False)


def test_amphib_link_logs_in_with_the_same_credentials(sitl: SitlProcess,
                                                       secrets: Path) -> None:
    at = ["--zenoh-connect", sitl.zenoh_endpoint, "--sysid", str(sitl.sysid)]
    r = _link("fault", *at, "--band", "2g4", "degrade", "--extra-loss-db", "3",
              "--zenoh-user", "op", "--zenoh-password-file", str(secrets / "op.pw"))
    assert r.returncode == 0 and "added #" in r.stdout, r.stderr
    r = _link("fault", *at, "--band", "2g4", "clear", "--zenoh-user", "op",
              "--zenoh-password-file", str(secrets / "op.pw"))
    assert r.returncode == 0 and "cleared 1" in r.stdout, r.stderr
    for login_args, text in (([], "wants --zenoh-user"),
                             (["--zenoh-user", "op", "--zenoh-password-file",
                               str(secrets / "wrong.pw")], "refused the login of op"),
                             (["--zenoh-user", "obs", "--zenoh-password-file",
                               str(secrets / "obs.pw")], "may not use faults")):
        r = _link("fault", *at, "--timeout", "1", "--band", "2g4", "blackout", *login_args)
        assert r.returncode == 1, (r.stdout, r.stderr)
        (line,) = r.stderr.strip().splitlines()
        assert text in line and "Traceback" not in r.stderr
    r = _link("status", *at, "--zenoh-user", "op")
    assert r.returncode == 2 and "go together" in r.stderr


USER_SUITE = '''
import pytest

USERS = {users!r}


@pytest.mark.amphib_sitl(speedup=5, extra_args=("--zenoh-users", USERS),
                         zenoh_login=("op", "op-secret"))
def test_link_faults_logs_in(sitl, link_faults):
    with link_faults.blackout("2g4", seconds=30):
        assert [f["kind"] for f in link_faults.active("2g4")] == ["blackout"]
    assert link_faults.active() == []
'''


@pytest.mark.timeout(180)
def test_the_pytest_plugin_logs_in(pytester: pytest.Pytester, secrets: Path) -> None:
    pytester.makepyfile(test_login=USER_SUITE.format(users=str(secrets / "users.txt")))
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--strict-markers",
                                           "-W", "error", "-q")
    result.assert_outcomes(passed=1)


# -- TLS through --zenoh-config --------------------------------------------------------------
def _openssl(*args: str, cwd: Path) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


@pytest.fixture(scope="module")
def certificates(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A throwaway CA and a server certificate for 127.0.0.1, made now with openssl."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed: TLS untested (user/password and access "
                    "control are tested above)")
    d = tmp_path_factory.mktemp("tls")
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out",
             "ca.pem", "-days", "1", "-subj", "/CN=amphib test CA", cwd=d)
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "server.key", "-out",
             "server.csr", "-subj", "/CN=localhost", cwd=d)
    (d / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1,DNS:localhost\n"
                               "basicConstraints=CA:FALSE\nextendedKeyUsage=serverAuth\n")
    _openssl("x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
             "-CAcreateserial", "-out", "server.pem", "-days", "1", "-extfile", "ext.cnf",
             cwd=d)
    (d / "server.json5").write_text(json.dumps({"transport": {"link": {"tls": {
        "listen_private_key": str(d / "server.key"),
        "listen_certificate": str(d / "server.pem")}}}}))
    (d / "client.json5").write_text(json.dumps({"transport": {"link": {"tls": {
        "root_ca_certificate": str(d / "ca.pem")}}}}))
    return d


def test_tls_with_a_login(tmp_path: Path, secrets: Path, certificates: Path) -> None:
    tls = f"tls/127.0.0.1:{free_tcp_port()}"
    args = ("--zenoh-listen", tls, "--zenoh-users", str(secrets / "users.txt"),
            "--zenoh-config", str(certificates / "server.json5"))
    with SitlProcess(tmp_path / "s", speedup=5.0, extra_args=args) as sitl:
        good = PlaneAuth(user="op", password=USERS["op"],
                         config_file=certificates / "client.json5")
        for auth, works in ((good, True),
                            (PlaneAuth(user="op", password=USERS["op"]), False),  # no CA
                            (PlaneAuth(user="op", password="wrong",
                                       config_file=certificates / "client.json5"), False)):
            session = open_session(connect=[tls], auth=auth)
            try:
                assert wait_for_peer(session, 2.0) is works
                if works:
                    reply = FaultClient(session, sitl.sysid).list("40m")
                    assert reply["ok"] and reply["link"]["down"]["up"] is True
            finally:
                session.close()


def test_a_client_config_file_that_zenoh_refuses_is_one_line(tmp_path: Path) -> None:
    conf = tmp_path / "c.json5"
    conf.write_text("{ not json5 at all")
    with pytest.raises(PlaneConfigError, match=r"^--zenoh-config .*c\.json5: "):
        open_session(connect=["tcp/127.0.0.1:1"], auth=PlaneAuth(config_file=conf))
