"""Link faults as a test or script injects them: ``LinkFaults`` over any ``FaultRequester``
(the zenoh ``FaultClient`` of a SITL process, or lockstep's in-process client). Each
injecting method (``blackout``, ``degrade``, ``corrupt``, ``duplicate``, ``reorder``,
``bandwidth``, ``inject``, ``schedule``) returns a ``FaultHandle`` that, used as a context
manager, removes what it added; ``active``, ``state`` and ``clear`` look and tidy up. The
pytest plugin's ``link_faults`` fixture is one (its docstring has the examples). Durations
are simulated seconds; a request the SITL refuses raises
``link_models.zenoh_session.FaultRefusedError`` with the reason.
"""

from __future__ import annotations

import contextlib
from types import TracebackType
from typing import Any

from link_models.zenoh_session import FaultRefusedError, FaultRequester

BANDS = ("2g4", "40m")


class FaultHandle:
    """Faults just injected on one band. Used as a context manager, they are removed on
    leaving the block (if they have not ended by then); ``remove()`` does it by hand."""

    def __init__(self, faults: LinkFaults, band: str, reply: dict[str, Any]) -> None:
        self._faults = faults
        self.band = band
        self.reply = reply
        self.ids: list[int] = list(reply.get("added", []))

    def remove(self) -> None:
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

    def __init__(self, client: FaultRequester) -> None:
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
        state: dict[str, Any] = self.client.list(band)["link"]
        return state
