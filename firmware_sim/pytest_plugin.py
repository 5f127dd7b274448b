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

import contextlib
from collections.abc import Iterator
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import pytest

from firmware_sim.testing import SitlProcess

if TYPE_CHECKING:
    from link_models.zenoh_session import FaultClient

BANDS = ("2g4", "40m")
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


class FaultHandle:
    """Faults just injected on one band. Used as a context manager, they are removed on
    leaving the block (if they have not ended by then); ``remove()`` does it by hand."""

    def __init__(self, faults: LinkFaults, band: str, reply: dict[str, Any]) -> None:
        self._faults = faults
        self.band = band
        self.reply = reply
        self.ids: list[int] = list(reply.get("added", []))

    def remove(self) -> None:
        from link_models.zenoh_session import FaultRefusedError

        now = self._faults.client.list(self.band)
        present = {f["id"] for f in now["active"] + now["pending"]}
        ids = [i for i in self.ids if i in present]
        if ids:
            # One may end between the list and the clear: gone either way.
            with contextlib.suppress(FaultRefusedError):
                self._faults.client.clear(self.band, ids=ids)

    def __enter__(self) -> FaultHandle:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.remove()


class LinkFaults:
    """Inject, list and clear faults on a SITL's links over zenoh (see the module docstring).

    Each injecting method returns a ``FaultHandle`` at once (the fault is already active:
    the SITL has confirmed it), usable as a context manager.
    """

    def __init__(self, client: FaultClient) -> None:
        self.client = client

    def inject(self, band: str, *faults: Any) -> FaultHandle:
        """``Fault`` values or their dicts, all or none."""
        return FaultHandle(self, band, self.client.inject(band, *faults))

    def schedule(self, band: str, entries: list[tuple[float, Any]]) -> FaultHandle:
        """``[(after_s, fault), ...]``: each starts ``after_s`` simulated seconds from now."""
        return FaultHandle(self, band, self.client.schedule(band, entries))

    def _one(self, kind: str, band: str, seconds: float | None, direction: str,
             magnitudes: dict[str, Any]) -> FaultHandle:
        fault: dict[str, Any] = {"kind": kind, "direction": direction, **magnitudes}
        if seconds is not None:
            fault["duration_s"] = seconds
        return self.inject(band, fault)

    def blackout(self, band: str, seconds: float | None = None,
                 direction: str = "both") -> FaultHandle:
        return self._one("blackout", band, seconds, direction, {})

    def degrade(self, band: str, seconds: float | None = None, direction: str = "both",
                **magnitudes: Any) -> FaultHandle:
        """``extra_loss_db``, ``loss_probability``, ``extra_latency_s``, ``burst_p``/``burst_r``."""
        return self._one("degrade", band, seconds, direction, magnitudes)

    def corrupt(self, band: str, seconds: float | None = None, direction: str = "both",
                **magnitudes: Any) -> FaultHandle:
        """``probability``, ``bit_flips``."""
        return self._one("corrupt", band, seconds, direction, magnitudes)

    def duplicate(self, band: str, seconds: float | None = None, direction: str = "both",
                  **magnitudes: Any) -> FaultHandle:
        """``probability``, ``delay_s``."""
        return self._one("duplicate", band, seconds, direction, magnitudes)

    def reorder(self, band: str, seconds: float | None = None, direction: str = "both",
                **magnitudes: Any) -> FaultHandle:
        """``probability``, ``delay_s``."""
        return self._one("reorder", band, seconds, direction, magnitudes)

    def bandwidth(self, band: str, bit_rate_bps: float, seconds: float | None = None,
                  direction: str = "both") -> FaultHandle:
        return self._one("bandwidth", band, seconds, direction, {"bit_rate_bps": bit_rate_bps})

    def clear(self, band: str | None = None, kind: str | None = None,
              direction: str | None = None) -> int:
        """Remove faults on ``band`` (every band if None); returns how many."""
        bands = BANDS if band is None else (band,)
        return sum(self.client.clear(b, kind=kind, direction=direction)["removed"]
                   for b in bands)

    def active(self, band: str | None = None) -> list[dict[str, Any]]:
        """The faults active now (each a dict with its ``band`` and ``id``)."""
        bands = BANDS if band is None else (band,)
        return [{"band": b, **f} for b in bands for f in self.client.list(b)["active"]]

    def state(self, band: str) -> dict[str, Any]:
        """The band's live link state (per direction: up, RSSI, SNR, PER, counters)."""
        return self.client.list(band)["link"]


@pytest.fixture
def link_faults(sitl: SitlProcess) -> Iterator[LinkFaults]:
    """Fault injection into the ``sitl`` fixture's SITL (see the module docstring)."""
    from link_models.zenoh_session import FaultClient

    session = sitl.open_zenoh()
    try:
        yield LinkFaults(FaultClient(session, sitl.sysid))
    finally:
        session.close()
