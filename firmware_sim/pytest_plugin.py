"""A pytest plugin (entry point ``pytest11`` ``amphib``): a real SITL per test and link faults.

Installed with the package, so a user's own suite gets two fixtures:

``sitl``
    An ``amphib-sitl`` subprocess (``firmware_sim.testing.SitlProcess``) on free loopback
    ports (UDP ground ports and its zenoh port) with its own state directory under the test's
    ``tmp_path``, torn down after the test. Listen on ``sitl.ground_port("2g4")`` (or ``"40m"``,
    ``"wired"``) for its MAVLink. Configure it with the marker::

        @pytest.mark.amphib_sitl(speedup=5, sysid=1, seed=0, params={"lipo_capacity_mah": 3000},
                                 extra_args=("--water", "sea"))

    or indirectly, ``@pytest.mark.parametrize("sitl", [{"speedup": 10}], indirect=True)``.

``link_faults``
    A client of that SITL's fault queryables (``amphib/<sysid>/link/<band>/fault``)::

        with link_faults.blackout("2g4", seconds=5):   # removed on leaving the block
            ...
        link_faults.degrade("40m", extra_loss_db=20, direction="down")   # until cleared
        link_faults.active()          # [{"band": "40m", "id": 2, "kind": "degrade", ...}]
        link_faults.clear()           # every band; or clear("2g4", kind="blackout")

    Durations are simulated seconds. A request the SITL refuses raises
    ``link_models.zenoh_session.FaultRefusedError`` with the reason.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from firmware_sim.testing import SitlProcess
from link_models.link_faults import FaultHandle, LinkFaults

__all__ = ["FaultHandle", "LinkFaults", "link_faults", "sitl"]
MARKER = "amphib_sitl"
_OPTIONS = {"speedup", "sysid", "seed", "params", "extra_args", "start_timeout_s"}


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        f"{MARKER}(speedup=5, sysid=1, seed=0, params={{}}, extra_args=()): configure the "
        "amphib `sitl` fixture (params: vehicle parameters NAME=VALUE; extra_args: more "
        "amphib-sitl options)")


def sitl_options(request: pytest.FixtureRequest) -> dict[str, Any]:
    """The ``sitl`` fixture's options: the marker's, then an indirect parameter's."""
    options: dict[str, Any] = {}
    marker = request.node.get_closest_marker(MARKER)
    if marker is not None:
        if marker.args:
            raise pytest.UsageError(f"@pytest.mark.{MARKER} takes keyword arguments only")
        options.update(marker.kwargs)
    param = getattr(request, "param", None)
    if param is not None:
        if not isinstance(param, dict):
            raise pytest.UsageError("an indirect sitl parameter must be a dict of options")
        options.update(param)
    unknown = sorted(set(options) - _OPTIONS)
    if unknown:
        raise pytest.UsageError(f"unknown {MARKER} option(s) {', '.join(unknown)} "
                                f"(options: {', '.join(sorted(_OPTIONS))})")
    return options


def make_sitl(state_dir: Path, options: dict[str, Any]) -> SitlProcess:
    """A ``SitlProcess`` (not started) from the fixture's options."""
    extra = list(options.get("extra_args", ()))
    for name, value in dict(options.get("params", {})).items():
        extra += ["--param", f"{name}={value}"]
    return SitlProcess(state_dir, speedup=float(options.get("speedup", 5.0)),
                       sysid=int(options.get("sysid", 1)), seed=int(options.get("seed", 0)),
                       extra_args=tuple(extra),
                       start_timeout_s=float(options.get("start_timeout_s", 60.0)))


@pytest.fixture
def sitl(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[SitlProcess]:
    """A running SITL on free loopback ports (see the module docstring)."""
    proc = make_sitl(tmp_path / "amphib-sitl-state", sitl_options(request))
    with proc:
        yield proc


@pytest.fixture
def link_faults(sitl: SitlProcess) -> Iterator[LinkFaults]:
    """Fault injection into the ``sitl`` fixture's SITL (see the module docstring)."""
    from link_models.zenoh_session import FaultClient

    session = sitl.open_zenoh()
    try:
        yield LinkFaults(FaultClient(session, sitl.sysid))
    finally:
        session.close()
