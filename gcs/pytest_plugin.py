"""A pytest plugin (entry point ``pytest11`` ``amphib``): a real SITL per test and link faults,
or a whole flight in lockstep.

Installed with the package, so a user's own suite gets three fixtures:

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
    ``link_models.zenoh_session.FaultRefusedError`` with the reason. Against a SITL that
    wants a login (``extra_args=("--zenoh-users", FILE)``) give the marker
    ``zenoh_login=("user", "password")``: the fixture logs in with it.

``lockstep``
    A runner of lockstep worlds (``gcs.lockstep``): the vehicle, both radio channels and a
    ground station in the test's process on one simulated clock, no sockets, no sleeps, the
    same run on every run. ``lockstep.run(main)`` awaits ``main(ls)`` in a fresh world
    (``ls.station``, ``ls.sitl``, ``ls.faults`` with the ``link_faults`` API) and returns what
    it returns; ``lockstep.fly(plan)`` flies a plan against the vehicle it describes. The
    marker takes ``amphib-sitl`` options as the ``sitl`` one does::

        @pytest.mark.amphib_lockstep(seed=3, params={"lipo_capacity_mah": 3000},
                                     extra_args=("--water", "sea"), links=("2g4", "40m"))
        def test_blackout_is_seen(lockstep):
            async def main(ls):
                await ls.station.wait_vehicle()
                with ls.faults.blackout("2g4", seconds=5):
                    await ls.station.sleep(3.0)
                    assert not ls.station.link_states()["2g4"].up
            lockstep.run(main)

    ``tlogs=True`` writes the ground station's tlogs under the test's ``tmp_path``
    (``lockstep.tlog_dir``).
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import pytest

from firmware_sim.testing import SitlProcess
from link_models.link_faults import FaultHandle, LinkFaults

if TYPE_CHECKING:
    from firmware_sim.sitl.vehicle import SitlConfig
    from gcs.lockstep import Lockstep
    from gcs.sequencer import FlightSummary
    from missions import Plan

__all__ = ["FaultHandle", "LinkFaults", "LockstepRunner", "link_faults", "lockstep", "sitl"]
T = TypeVar("T")
MARKER = "amphib_sitl"
_OPTIONS = {"speedup", "sysid", "seed", "params", "extra_args", "start_timeout_s",
            "zenoh_login"}
LOCKSTEP_MARKER = "amphib_lockstep"
_LOCKSTEP_OPTIONS = {"sysid", "seed", "params", "extra_args", "links", "tlogs"}


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        f"{MARKER}(speedup=5, sysid=1, seed=0, params={{}}, extra_args=(), "
        "zenoh_login=None): configure the amphib `sitl` fixture (params: vehicle parameters "
        "NAME=VALUE; extra_args: more amphib-sitl options; zenoh_login: (user, password) for "
        "a SITL started with --zenoh-users)")
    config.addinivalue_line(
        "markers",
        f"{LOCKSTEP_MARKER}(sysid=1, seed=0, params={{}}, extra_args=(), links=('2g4', '40m', "
        "'wired'), tlogs=False): configure the amphib `lockstep` fixture (extra_args: "
        "amphib-sitl options)")


def sitl_options(request: pytest.FixtureRequest, marker_name: str = MARKER,
                 allowed: set[str] = _OPTIONS, fixture: str = "sitl") -> dict[str, Any]:
    """A fixture's options: the marker's, then an indirect parameter's."""
    options: dict[str, Any] = {}
    marker = request.node.get_closest_marker(marker_name)
    if marker is not None:
        if marker.args:
            raise pytest.UsageError(f"@pytest.mark.{marker_name} takes keyword arguments only")
        options.update(marker.kwargs)
    param = getattr(request, "param", None)
    if param is not None:
        if not isinstance(param, dict):
            raise pytest.UsageError(f"an indirect {fixture} parameter must be a dict of options")
        options.update(param)
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise pytest.UsageError(f"unknown {marker_name} option(s) {', '.join(unknown)} "
                                f"(options: {', '.join(sorted(allowed))})")
    return options


def _sitl_argv(options: dict[str, Any]) -> list[str]:
    """The amphib-sitl options a fixture's ``params`` and ``extra_args`` stand for."""
    extra = list(options.get("extra_args", ()))
    for name, value in dict(options.get("params", {})).items():
        extra += ["--param", f"{name}={value}"]
    return extra


def _zenoh_login(options: dict[str, Any]) -> Any:
    """The marker's ``zenoh_login`` (a ``(user, password)`` pair) as a ``PlaneAuth``."""
    login = options.get("zenoh_login")
    if login is None:
        return None
    from link_models.zenoh_session import PlaneAuth

    if isinstance(login, PlaneAuth):
        return login
    try:
        user, password = login
    except (TypeError, ValueError):
        raise pytest.UsageError("zenoh_login must be a (user, password) pair") from None
    return PlaneAuth(user=str(user), password=str(password))


def make_sitl(state_dir: Path, options: dict[str, Any]) -> SitlProcess:
    """A ``SitlProcess`` (not started) from the fixture's options."""
    extra = _sitl_argv(options)
    return SitlProcess(state_dir, speedup=float(options.get("speedup", 5.0)),
                       sysid=int(options.get("sysid", 1)), seed=int(options.get("seed", 0)),
                       extra_args=tuple(extra),
                       start_timeout_s=float(options.get("start_timeout_s", 60.0)),
                       zenoh_auth=_zenoh_login(options))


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
        session.close()  # type: ignore[no-untyped-call]  # zenoh's stub leaves it bare


class LockstepRunner:
    """Lockstep worlds configured by the ``amphib_lockstep`` marker (module docstring)."""

    def __init__(self, config: SitlConfig, links: tuple[str, ...], tlog_dir: Path | None
                 ) -> None:
        self.config = config
        self.links = links
        self.tlog_dir = tlog_dir

    def run(self, main: Callable[[Lockstep], Awaitable[T]], **options: Any) -> T:
        """``gcs.lockstep.run(main, config, ...)`` with the marker's configuration."""
        from gcs import lockstep

        options.setdefault("links", self.links)
        options.setdefault("tlog_dir", self.tlog_dir)
        return lockstep.run(main, self.config, **options)

    def fly(self, plan: Plan | str | Path, **options: Any) -> FlightSummary:
        """Fly a plan (a ``Plan``, a file or a ready plan's name) with the vehicle it
        describes; the marker's seed, sysid, links and ``params`` apply."""
        import missions
        from gcs import lockstep

        if not isinstance(plan, missions.Plan):
            plan = missions.load(plan) if Path(plan).exists() else missions.load_ready(str(plan))
        config = lockstep.config_for_plan(plan, seed=self.config.seed, sysid=self.config.sysid,
                                          params=self.config.vehicle_params,
                                          gps=self.config.gps)
        options.setdefault("links", self.links)
        options.setdefault("out", self.tlog_dir)
        return lockstep.fly_config(plan, config, **options)


@pytest.fixture
def lockstep(request: pytest.FixtureRequest, tmp_path: Path) -> LockstepRunner:
    """Lockstep worlds for this test (see the module docstring)."""
    from firmware_sim.cli import UsageError, config_from_argv
    from protocols.vocabulary import LINKS

    options = sitl_options(request, LOCKSTEP_MARKER, _LOCKSTEP_OPTIONS, "lockstep")
    argv = [*_sitl_argv(options), "--seed", str(int(options.get("seed", 0))),
            "--sysid", str(int(options.get("sysid", 1)))]
    try:
        config = config_from_argv(argv)
    except UsageError as exc:
        raise pytest.UsageError(f"@pytest.mark.{LOCKSTEP_MARKER}: {exc}") from None
    links = tuple(options.get("links", LINKS))
    return LockstepRunner(config, links, tmp_path / "tlogs" if options.get("tlogs") else None)
