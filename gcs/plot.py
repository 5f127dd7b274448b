"""A picture of a flight from its tlogs (``amphib-gcs plot``, the ``plot`` extra: matplotlib).

    series = extract_series([out / "2g4.tlog", out / "40m.tlog", out / "wired.tlog"])
    plot_flight({"2g4": out / "2g4.tlog", "wired": out / "wired.tlog"}, out / "flight.png")

One tlog per link; given a list, a link is named by its file's stem (``2g4.tlog`` is ``2g4``).
The picture has, against seconds since the first record of any tlog:

- altitude and depth (GLOBAL_POSITION_INT.relative_alt, negative under water), the background
  shaded by the medium the vehicle reports (NAMED_VALUE_INT ``MEDIUM``);
- link health per band: messages from the vehicle received per second on each link, and the
  ground radio's RSSI (RADIO_STATUS), then a strip per link that is dark wherever nothing came
  from the vehicle for more than ``LINK_LOSS_S`` (RADIO_STATUS, the radio's own report, does not
  count as hearing the vehicle);
- the mode timeline from the vehicle's HEARTBEATs (component 1; the ground station's own
  heartbeats, system 255, are in the tlogs too and are left out);
- beside them the track, in metres north and east of its first point, coloured by medium.

A message that arrived on several links is counted once in the flight's series (positions and
media by their ``time_boot_ms``) and once per link in its link's health. Only one vehicle is
drawn: the ``sysid`` given, or else the system whose heartbeats are most numerous.

``extract_series`` needs only numpy; matplotlib is imported when drawing, so a missing extra is a
clear ``PlotError`` and not an import failure of this module.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Generic, NoReturn, TypeVar

import numpy as np

from gcs.tlog import TlogFormatError, read_tlog
from protocols.base import mavlink as m
from protocols.console import EXIT_FAILED, EXIT_USAGE
from protocols.modes import Mode
from protocols.vocabulary import MEDIUM_NAMES

__all__ = [
    "LINK_LOSS_S",
    "MODE_NAMES",
    "FlightSeries",
    "LinkSeries",
    "PlotError",
    "PlotInputError",
    "Span",
    "extract_series",
    "plot_flight",
    "plot_main",
    "plot_series",
]

MODE_NAMES: dict[int, str] = {int(mode): mode.name for mode in Mode}  # in the enum's order
MEDIUM_COLOURS: dict[int, str] = {0: "#9ecae1", 1: "#41b6c4", 2: "#08306b", 3: "#a6761d"}
LINK_COLOURS: dict[str, str] = {"2g4": "tab:orange", "40m": "tab:purple", "wired": "tab:grey"}
LINK_LOSS_S = 1.5  # the ground station's link-loss threshold
GCS_SYSID = 255
_EARTH_RADIUS_M = 6_371_000.0


class PlotError(Exception):
    """A user-facing failure (missing file, not a tlog, no data, no matplotlib): one line."""


class PlotInputError(PlotError):
    """A tlog that is missing, unreadable or holds nothing to plot: the user's input."""


@dataclass(frozen=True)
class Span:
    """A stretch of time, in seconds since the flight's start, with one value (a mode, a
    medium) and its name."""

    start_s: float
    end_s: float
    value: int
    name: str


@dataclass
class LinkSeries:
    """What one link carried: when vehicle messages arrived, and its radio's RSSI."""

    name: str
    message_times_s: np.ndarray  # arrival of each message from the vehicle
    rssi_times_s: np.ndarray
    rssi: np.ndarray  # RADIO_STATUS.rssi of the ground radio (SiK units, 0-255)
    dark_periods: list[tuple[float, float]] = field(default_factory=list)

    def rate(self, duration_s: float, bin_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Messages per second in ``bin_s`` bins: (bin start times, rates); the last bin, cut
        short by the end of the recording, is divided by its own length."""
        n = max(1, math.ceil(duration_s / bin_s))
        edges = np.minimum(np.arange(n + 1) * bin_s, duration_s)
        counts, _ = np.histogram(self.message_times_s, bins=edges)
        return edges[:-1], counts / np.maximum(np.diff(edges), 1e-9)


@dataclass
class FlightSeries:
    """The flight's time series, every time in seconds since ``t0_unix_s``."""

    t0_unix_s: float
    duration_s: float
    sysid: int | None
    links: dict[str, LinkSeries]
    altitude_times_s: np.ndarray
    altitude_m: np.ndarray  # relative to home, negative under water
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    track_medium: np.ndarray  # the medium at each track point, -1 before the first report
    modes: list[Span]
    media: list[Span]

    @property
    def mode_names(self) -> list[str]:
        """The modes flown, in order (one name per span: a mode left and re-entered twice)."""
        return [s.name for s in self.modes]

    @property
    def medium_names(self) -> list[str]:
        """The media passed through, in order, one name per span."""
        return [s.name for s in self.media]


def _named(tlogs: Mapping[str, Path | str] | Iterable[Path | str]) -> dict[str, Path]:
    if isinstance(tlogs, Mapping):
        return {str(k): Path(v) for k, v in tlogs.items()}
    out: dict[str, Path] = {}
    for p in map(Path, tlogs):
        name, n = p.stem, 2
        while name in out:  # the same stem twice (two runs): keep both
            name, n = f"{p.stem} ({n})", n + 1
        out[name] = p
    return out


def _read(path: Path) -> list[tuple[float, Any]]:
    if not path.exists():
        raise PlotInputError(f"no such file: {path}")
    if not path.is_file():
        raise PlotInputError(f"not a file: {path}")
    try:
        return [(t, msg) for t, msg in read_tlog(path) if msg.get_type() != "BAD_DATA"]
    except TlogFormatError as exc:
        raise PlotInputError(str(exc)) from None
    except OSError as exc:
        raise PlotInputError(f"cannot read {path}: {exc.strerror or exc}") from None


def _is_vehicle_heartbeat(msg: Any) -> bool:
    return bool(msg.get_type() == "HEARTBEAT" and msg.get_srcComponent() == 1
                and msg.get_srcSystem() != GCS_SYSID and msg.type != m.MAV_TYPE_GCS)


def _spans(samples: Sequence[tuple[float, int]], names: Mapping[int, str], end_s: float,
           hold_s: float) -> list[Span]:
    """Runs of equal values; the last lasts ``hold_s`` past its last sample (up to the end)."""
    spans: list[Span] = []
    start: float | None = None
    value = 0
    last = 0.0
    for t, v in sorted(samples):
        if start is None:
            start, value = t, v
        elif v != value:
            spans.append(Span(start, t, value, names.get(value, str(value))))
            start, value = t, v
        last = t
    if start is not None:
        spans.append(Span(start, max(start, min(end_s, last + hold_s)), value,
                          names.get(value, str(value))))
    return spans


T = TypeVar("T")


class _Once(Generic[T]):
    """Samples keyed by the vehicle's ``time_boot_ms``, each kept once although it arrived on
    several links; the same boot time more than ``SAME_S`` apart is another boot (a restart)."""

    SAME_S = 10.0

    def __init__(self) -> None:
        self._seen: dict[int, list[tuple[float, T]]] = {}

    def add(self, boot_ms: int, t: float, sample: T) -> None:
        seen = self._seen.setdefault(boot_ms, [])
        if all(abs(t - t_seen) > self.SAME_S for t_seen, _ in seen):
            seen.append((t, sample))

    def values(self) -> list[T]:
        return [sample for seen in self._seen.values() for _, sample in seen]


def _dark(times: np.ndarray, duration_s: float) -> list[tuple[float, float]]:
    if times.size == 0:
        return [(0.0, duration_s)]
    edges = np.concatenate([[0.0], times, [duration_s]])
    gaps = np.diff(edges)
    return [(float(edges[i]), float(edges[i + 1])) for i in np.flatnonzero(gaps > LINK_LOSS_S)]


def extract_series(tlogs: Mapping[str, Path | str] | Iterable[Path | str], *,
                   sysid: int | None = None) -> FlightSeries:
    """Read the tlogs (one per link) into the series the plot draws. Raises ``PlotError``
    for a missing file, a file that is not a tlog, or tlogs holding no message at all."""
    paths = _named(tlogs)
    if not paths:
        raise PlotInputError("no tlog given")
    records = {name: _read(path) for name, path in paths.items()}
    stamps = [t for recs in records.values() for t, _ in recs]
    if not stamps:
        raise PlotInputError("no MAVLink messages in " + ", ".join(map(str, paths.values())))
    t0, t_end = min(stamps), max(stamps)
    duration = max(t_end - t0, 1e-3)
    if sysid is None:
        beats = Counter(msg.get_srcSystem() for recs in records.values() for _, msg in recs
                        if _is_vehicle_heartbeat(msg))
        sysid = beats.most_common(1)[0][0] if beats else None

    links: dict[str, LinkSeries] = {}
    positions = _Once[tuple[float, float, float, float]]()
    media = _Once[tuple[float, int]]()
    modes: list[tuple[float, int]] = []
    for name, recs in records.items():
        heard, rssi_t, rssi = [], [], []
        for t_abs, msg in recs:
            t = t_abs - t0
            kind = msg.get_type()
            if kind == "RADIO_STATUS":
                rssi_t.append(t)
                rssi.append(msg.rssi)
                continue
            if msg.get_srcSystem() != sysid:
                continue
            heard.append(t)
            if kind == "GLOBAL_POSITION_INT":
                positions.add(msg.time_boot_ms, t, (t, msg.relative_alt / 1000.0,
                                                    msg.lat / 1e7, msg.lon / 1e7))
            elif kind == "NAMED_VALUE_INT" and msg.name == "MEDIUM":
                media.add(msg.time_boot_ms, t, (t, int(msg.value)))
            elif _is_vehicle_heartbeat(msg):
                modes.append((t, int(msg.custom_mode)))
        times = np.sort(np.asarray(heard, dtype=float))
        links[name] = LinkSeries(name, times, np.asarray(rssi_t, dtype=float),
                                 np.asarray(rssi, dtype=float), _dark(times, duration))

    pos = np.array(sorted(positions.values()), dtype=float).reshape(-1, 4)
    medium_samples = sorted(media.values())
    fixed = (pos[:, 2] != 0.0) | (pos[:, 3] != 0.0)  # 0,0 is "no position yet"
    track_t = pos[fixed, 0]
    if medium_samples:
        mt = np.array([t for t, _ in medium_samples])
        mv = np.array([v for _, v in medium_samples])
        idx = np.searchsorted(mt, track_t, side="right") - 1
        track_medium = np.where(idx >= 0, mv[np.clip(idx, 0, None)], -1)
    else:
        track_medium = np.full(track_t.shape, -1)
    return FlightSeries(
        t0_unix_s=t0, duration_s=duration, sysid=sysid, links=links,
        altitude_times_s=pos[:, 0], altitude_m=pos[:, 1],
        lat_deg=pos[fixed, 2], lon_deg=pos[fixed, 3], track_medium=track_medium.astype(int),
        modes=_spans(modes, MODE_NAMES, duration, hold_s=1.0),
        media=_spans(medium_samples, MEDIUM_NAMES, duration, hold_s=1.0))


def _matplotlib() -> tuple[Any, Any]:
    """matplotlib's Figure and Patch, without pyplot (no GUI backend, no global state)."""
    try:
        import matplotlib  # noqa: F401  (first, so a missing package is noticed here)
        from matplotlib.figure import Figure
        from matplotlib.patches import Patch
    except ImportError:
        raise PlotError("matplotlib is not installed; install the plot extra: "
                        "pip install 'amphib-sitl[plot]'") from None
    return Figure, Patch


def plot_flight(tlogs: Mapping[str, Path] | Sequence[Path], out_png: Path) -> None:
    """Draw the flight in ``tlogs`` (one per link) into the PNG ``out_png``. Raises
    ``PlotError`` (one line) for a missing or bad tlog or a missing matplotlib, and
    ``OSError`` if the PNG cannot be written."""
    _matplotlib()  # before reading anything: fail fast
    plot_series(extract_series(tlogs), out_png)


def plot_series(series: FlightSeries, out_png: Path) -> None:
    """Draw already extracted series into the PNG ``out_png``."""
    Figure, Patch = _matplotlib()
    fig = Figure(figsize=(15, 10), dpi=100, layout="constrained")
    grid = fig.add_gridspec(4, 2, width_ratios=(2.3, 1), height_ratios=(3, 2, 1.1, 1))
    ax_alt = fig.add_subplot(grid[0, 0])
    ax_rate = fig.add_subplot(grid[1, 0], sharex=ax_alt)
    ax_dark = fig.add_subplot(grid[2, 0], sharex=ax_alt)
    ax_mode = fig.add_subplot(grid[3, 0], sharex=ax_alt)
    ax_track = fig.add_subplot(grid[:, 1])
    start = datetime.fromtimestamp(series.t0_unix_s, UTC).strftime("%Y-%m-%d %H:%M:%S UTC")
    who = f"system {series.sysid}" if series.sysid is not None else "no vehicle heard"
    fig.suptitle(f"{who}, {start}, {series.duration_s:.0f} s, links: "
                 + ", ".join(series.links))

    _draw_altitude(ax_alt, series, Patch)
    _draw_rates(ax_rate, series)
    _draw_dark(ax_dark, series)
    _draw_modes(ax_mode, series)
    _draw_track(ax_track, series, Patch)
    ax_alt.set_xlim(0.0, series.duration_s)
    for ax in (ax_alt, ax_rate, ax_dark):
        ax.tick_params(labelbottom=False)
    ax_mode.set_xlabel("time since start (s)")
    fig.savefig(Path(out_png), format="png")


def _draw_altitude(ax: Any, s: FlightSeries, Patch: Any) -> None:
    for span in s.media:
        ax.axvspan(span.start_s, span.end_s, color=MEDIUM_COLOURS.get(span.value, "0.8"),
                   alpha=0.3, linewidth=0)
    ax.axhline(0.0, color="0.4", linewidth=0.8, linestyle="--")
    if s.altitude_times_s.size:
        ax.plot(s.altitude_times_s, s.altitude_m, color="black", linewidth=1.3)
    else:
        ax.text(0.5, 0.5, "no GLOBAL_POSITION_INT", transform=ax.transAxes, ha="center")
    ax.set_ylabel("altitude / depth (m)")
    ax.set_title("altitude (negative: depth), shaded by medium", loc="left", fontsize=10)
    handles = [Patch(color=MEDIUM_COLOURS.get(v, "0.8"), alpha=0.5, label=MEDIUM_NAMES[v])
               for v in dict.fromkeys(sp.value for sp in s.media) if v in MEDIUM_NAMES]
    if handles:
        ax.legend(handles=handles, loc="upper right", fontsize=8)


def _colour(name: str, i: int) -> str:
    return LINK_COLOURS.get(name, f"C{i % 10}")


def _draw_rates(ax: Any, s: FlightSeries) -> None:
    twin = None
    for i, (name, link) in enumerate(s.links.items()):
        t, rate = link.rate(s.duration_s)
        ax.step(np.append(t, s.duration_s), np.append(rate, rate[-1]), where="post",
                color=_colour(name, i), label=f"{name} msg/s")
        if link.rssi.size:
            if twin is None:
                twin = ax.twinx()
                twin.set_ylabel("RSSI")
                twin.set_ylim(0, 260)
            twin.plot(link.rssi_times_s, link.rssi, linestyle=":", marker=".", markersize=3,
                      color=_colour(name, i), label=f"{name} RSSI")
    ax.set_ylabel("messages / s")
    ax.set_ylim(bottom=0)
    ax.set_title("link health: vehicle messages per second (solid), ground radio RSSI "
                 "(dotted)", loc="left", fontsize=10)
    handles, labels = ax.get_legend_handles_labels()
    if twin is not None:
        h2, l2 = twin.get_legend_handles_labels()
        handles, labels = handles + h2, labels + l2
    if handles:
        ax.legend(handles, labels, loc="upper right", fontsize=7, ncol=2)


def _draw_dark(ax: Any, s: FlightSeries) -> None:
    names = list(s.links)
    for i, name in enumerate(names):
        ax.broken_barh([(0.0, s.duration_s)], (i - 0.4, 0.8), color=_colour(name, i),
                       alpha=0.6)
        dark = [(a, b - a) for a, b in s.links[name].dark_periods]
        if dark:
            ax.broken_barh(dark, (i - 0.4, 0.8), color="0.08")
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(-0.6, len(names) - 0.4)
    ax.set_title(f"links: dark where nothing came from the vehicle for > {LINK_LOSS_S} s",
                 loc="left", fontsize=10)


def _draw_modes(ax: Any, s: FlightSeries) -> None:
    order = {name: i for i, name in enumerate(MODE_NAMES.values())}
    for span in s.modes:
        width = span.end_s - span.start_s
        ax.broken_barh([(span.start_s, width)], (0, 1),
                       color=f"C{order.get(span.name, len(order)) % 10}", alpha=0.8)
        if width > 0.06 * s.duration_s:
            ax.text(span.start_s + width / 2, 0.5, span.name, ha="center", va="center",
                    fontsize=8, color="white", fontweight="bold")
    if not s.modes:
        ax.text(0.5, 0.5, "no vehicle HEARTBEAT", transform=ax.transAxes, ha="center")
    ax.set_yticks([])
    ax.set_ylim(0, 1)
    ax.set_title("mode (HEARTBEAT custom_mode)", loc="left", fontsize=10)


def _draw_track(ax: Any, s: FlightSeries, Patch: Any) -> None:
    ax.set_title("track, coloured by medium", loc="left", fontsize=10)
    if not s.lat_deg.size:
        ax.text(0.5, 0.5, "no position", transform=ax.transAxes, ha="center")
        return
    lat0, lon0 = float(s.lat_deg[0]), float(s.lon_deg[0])
    north = np.radians(s.lat_deg - lat0) * _EARTH_RADIUS_M
    east = np.radians(s.lon_deg - lon0) * _EARTH_RADIUS_M * math.cos(math.radians(lat0))
    ax.plot(east, north, color="0.7", linewidth=0.6)
    colours = [MEDIUM_COLOURS.get(int(v), "0.5") for v in s.track_medium]
    ax.scatter(east, north, c=colours, s=9, zorder=3)
    ax.plot(east[:1], north[:1], marker="^", color="green", markersize=9, linestyle="none",
            zorder=4)
    ax.plot(east[-1:], north[-1:], marker="s", color="red", markersize=7, linestyle="none",
            zorder=4)
    span = max(float(np.ptp(east)), float(np.ptp(north)), 2.0)
    ax.set_xlim(float(east.mean()) - span * 0.6, float(east.mean()) + span * 0.6)
    ax.set_ylim(float(north.mean()) - span * 0.6, float(north.mean()) + span * 0.6)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(f"east of {lat0:.6f}, {lon0:.6f} (m)")
    ax.set_ylabel("north (m)")
    media = sorted(v for v in set(s.track_medium.tolist()) if v in MEDIUM_NAMES)
    handles = [Patch(color=MEDIUM_COLOURS[v], label=MEDIUM_NAMES[v]) for v in media]
    handles += [Patch(color="green", label="start"), Patch(color="red", label="end")]
    ax.legend(handles=handles, loc="upper right", fontsize=8)


class _PlotUsageError(Exception):
    """A command-line mistake: one line."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, not argparse's usage block
        raise _PlotUsageError(f"{self.prog}: {message}")


def plot_main(argv: Sequence[str] | None = None) -> int:
    """``amphib-gcs plot TLOG [TLOG...] [-o OUT.png]``: 0 when the PNG is written; otherwise one
    line on stderr and 2 for a usage mistake or a tlog that is missing or unreadable, 1 when
    the plot could not be made or written (``protocols.console``'s codes)."""
    parser = _Parser(
        prog="amphib-gcs plot",
        description="Draw a flight from its tlogs (one per link, named by file stem: "
                    "2g4.tlog, 40m.tlog, wired.tlog).")
    parser.add_argument("tlogs", nargs="+", type=Path, metavar="TLOG")
    parser.add_argument("-o", "--output", type=Path, default=None,
                        help="the PNG to write (default: flight.png beside the first TLOG)")
    try:
        args = parser.parse_args(argv)
    except _PlotUsageError as exc:
        print(exc, file=sys.stderr)
        return EXIT_USAGE
    except SystemExit as exc:  # --help: argparse has printed it
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    out = args.output or args.tlogs[0].parent / "flight.png"
    try:
        plot_flight(list(args.tlogs), out)
    except PlotInputError as exc:
        print(f"amphib-gcs plot: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except PlotError as exc:
        print(f"amphib-gcs plot: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:
        print(f"amphib-gcs plot: cannot write {out}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAILED
    print(f"amphib-gcs plot: wrote {out}")
    return 0
