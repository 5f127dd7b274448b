"""The SITL's ready file: where a program that started ``amphib-sitl`` learns, without reading
its log, that it is up and where its sockets are.

``amphib-sitl --ready-file PATH`` writes PATH once every socket is bound and the simulation
plane listens, before the first simulated step, and removes it when the SITL stops. It is
JSON, written whole (a temporary file renamed into place), so a reader sees all of it or
nothing::

    {"format": "amphib-sitl-ready", "version": 1, "pid": 4242, "sysid": 1, "instance": 0,
     "speedup": 1.0,                                  # or "max"
     "links": {"2g4": {"vehicle": ["127.0.0.1", 41234], "ground": ["127.0.0.1", 14550]}, ...},
     "zenoh": ["tcp/127.0.0.1:7450"]}                 # or null: no simulation plane

``vehicle`` is the vehicle's own socket for the link, ``ground`` where it sends.

A fleet (``--fleet N``) writes the same fields for its first vehicle, so a reader of one
vehicle reads it unchanged, and adds ``fleet``: every vehicle, the first included, in order::

     "fleet": [{"sysid": 1, "instance": 0, "links": {...}, "zenoh": [...]},
               {"sysid": 2, "instance": 1, "links": {...}, "zenoh": [...]}, ...]

(``links`` and ``zenoh`` as above). A single vehicle started without ``--fleet`` has no
``fleet`` field.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

FORMAT = "amphib-sitl-ready"
VERSION = 1

Address = tuple[str, int]


@dataclass(frozen=True)
class Readiness:
    """What a ready file says."""

    pid: int
    sysid: int
    instance: int
    speedup: float  # inf: flat out
    vehicle: dict[str, Address]  # link -> the vehicle's own socket
    ground: dict[str, Address]  # link -> where it sends
    zenoh: tuple[str, ...] | None  # where its simulation plane listens; None: no plane
    # Every vehicle of a fleet (this one first), each a Readiness without a fleet of its own;
    # None: started as a single vehicle.
    fleet: tuple[Readiness, ...] | None = None

    def _vehicle_fields(self) -> dict[str, Any]:
        links = {name: {"vehicle": list(self.vehicle[name]), "ground": list(self.ground[name])}
                 for name in self.vehicle}
        return {"sysid": self.sysid, "instance": self.instance, "links": links,
                "zenoh": None if self.zenoh is None else list(self.zenoh)}

    def to_json(self) -> str:
        fields = self._vehicle_fields()
        data: dict[str, Any] = {
            "format": FORMAT, "version": VERSION, "pid": self.pid, "sysid": fields["sysid"],
            "instance": fields["instance"],
            "speedup": "max" if math.isinf(self.speedup) else self.speedup,
            "links": fields["links"], "zenoh": fields["zenoh"]}
        if self.fleet is not None:
            data["fleet"] = [each._vehicle_fields() for each in self.fleet]
        return json.dumps(data, indent=1) + "\n"

    @classmethod
    def from_json(cls, text: str) -> Readiness:
        """``ValueError`` saying what is wrong for a file that is not a ready file."""
        data: Any = json.loads(text)
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ValueError(f"not an {FORMAT} file")
        if data.get("version") != VERSION:
            raise ValueError(f"{FORMAT} version {data.get('version')!r}; this reads {VERSION}")
        speed = data["speedup"]
        pid, speedup = int(data["pid"]), math.inf if speed == "max" else float(speed)
        fleet = None
        if data.get("fleet") is not None:
            fleet = tuple(_vehicle(each, pid, speedup) for each in data["fleet"])
        return dataclasses.replace(_vehicle(data, pid, speedup), fleet=fleet)


def _vehicle(data: Any, pid: int, speedup: float) -> Readiness:
    links = data["links"]
    return Readiness(pid=pid, sysid=int(data["sysid"]), instance=int(data["instance"]),
                     speedup=speedup,
                     vehicle={n: (str(v["vehicle"][0]), int(v["vehicle"][1]))
                              for n, v in links.items()},
                     ground={n: (str(v["ground"][0]), int(v["ground"][1]))
                             for n, v in links.items()},
                     zenoh=None if data["zenoh"] is None else tuple(data["zenoh"]))


def write(path: Path, readiness: Readiness) -> None:
    """``readiness`` at ``path``, whole or not at all (a rename within its directory)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(readiness.to_json(), encoding="utf-8")
    tmp.replace(path)


def read(path: Path) -> Readiness | None:
    """The ready file at ``path``, or None while there is none."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    return Readiness.from_json(text)
