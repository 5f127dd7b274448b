"""The pytest plugin (entry point ``pytest11`` ``amphib``) from a user's point of view: a small
test file using the ``sitl`` and ``link_faults`` fixtures, run by pytester in a subprocess."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

TIME_DOC = Path(__file__).resolve().parents[1] / "docs" / "time.md"


def documented_example(name: str) -> str:
    """The python block after ``<!-- example: NAME -->`` in docs/time.md, as written."""
    text = TIME_DOC.read_text()
    found = re.search(rf"<!-- example: {name} -->\n```python\n(.*?)```", text, re.S)
    assert found, f"no example {name!r} in {TIME_DOC}"
    return found.group(1)

USER_TESTS = '''
import socket
import time

import pytest
from pymavlink import mavutil

from link_models.zenoh_session import FaultRefusedError


def vehicle_messages(port, seconds):
    """Messages from the vehicle (not the local radio's RADIO_STATUS) over ``seconds``."""
    mav = mavutil.mavlink.MAVLink(None)
    n, deadline = 0, time.monotonic() + seconds
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", port))
        s.settimeout(0.05)
        while time.monotonic() < deadline:
            try:
                data = s.recv(65535)
            except TimeoutError:
                continue
            n += sum(1 for m in mav.parse_buffer(data) or []
                     if m.get_type() not in ("RADIO_STATUS", "BAD_DATA"))
    return n


@pytest.mark.amphib_sitl(speedup=5, sysid=7)
def test_blackout_as_a_context_manager(sitl, link_faults):
    port = sitl.ground_port("2g4")
    assert vehicle_messages(port, 0.3) > 3
    with link_faults.blackout("2g4", seconds=60) as handle:
        assert handle.ids and [f["kind"] for f in link_faults.active("2g4")] == ["blackout"]
        time.sleep(0.05)
        assert vehicle_messages(port, 0.4) == 0
    assert link_faults.active() == []
    assert vehicle_messages(port, 0.3) > 3
    assert sitl.sysid == 7


@pytest.mark.amphib_sitl(speedup=5, params={"lipo_capacity_mah": 3000})
def test_plain_calls_clear_state_and_refusals(sitl, link_faults):
    link_faults.degrade("40m", extra_loss_db=10, direction="down")
    link_faults.corrupt("2g4", seconds=30, probability=0.5)
    assert sorted(f["band"] for f in link_faults.active()) == ["2g4", "40m"]
    assert link_faults.state("40m")["down"]["faults"][0]["extra_loss_db"] == 10
    assert link_faults.clear() == 2 and link_faults.active() == []
    with pytest.raises(FaultRefusedError, match="duration_s must be > 0"):
        link_faults.blackout("2g4", seconds=-1)
    assert link_faults.active() == []


@pytest.mark.parametrize("sitl", [{"speedup": 8, "sysid": 9}], indirect=True)
def test_indirect_parameters(sitl, link_faults):
    assert sitl.sysid == 9 and sitl.speedup == 8
    h = link_faults.schedule("2g4", [(100.0, {"kind": "blackout", "duration_s": 1})])
    assert h.reply["pending"] and link_faults.active() == []
'''


@pytest.mark.timeout(180)
def test_a_user_suite_injects_link_faults_in_a_few_lines(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_user=USER_TESTS)
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--strict-markers",
                                           "-W", "error", "-q")
    result.assert_outcomes(passed=3)


def test_the_marker_is_registered_and_bad_options_are_refused(
        pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_bad='''
import pytest

@pytest.mark.amphib_sitl(speed=3)
def test_typo(sitl):
    pass
''')
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--strict-markers", "-q")
    result.assert_outcomes(errors=1)
    result.stdout.fnmatch_lines(["*unknown amphib_sitl option(s) speed*"])
    markers = pytester.runpytest_subprocess("--markers")
    markers.stdout.fnmatch_lines(["@pytest.mark.amphib_sitl(*"])


@pytest.mark.timeout(180)
def test_the_documented_examples_work_as_written(pytester: pytest.Pytester) -> None:
    pytester.makepyfile(test_doc_sitl=documented_example("sitl"),
                        test_doc_lockstep=documented_example("lockstep"))
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "--strict-markers",
                                           "-W", "error", "-q")
    result.assert_outcomes(passed=3)
