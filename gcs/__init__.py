"""The ground station: links, protocol clients, the amphibious sequencer (docs/gcs.md).

    async with GroundStation.for_instance(0) as gs:
        summary = await fly(gs, missions.load_ready("smoke"), on_event=print)
"""

from gcs.errors import GcsError, NoLinkError, ProtocolError, RefusedError, TimedOutError
from gcs.sequencer import (
    HOME_TOLERANCE_M,
    FlightSummary,
    PreflightError,
    Sequencer,
    SequencerEvent,
    Timeouts,
    fly,
)
from gcs.station import GroundStation, instance_links
from gcs.vehicle import Vehicle

__all__ = ["HOME_TOLERANCE_M", "FlightSummary", "GcsError", "GroundStation", "NoLinkError",
           "PreflightError", "ProtocolError", "RefusedError", "Sequencer", "SequencerEvent",
           "TimedOutError", "Timeouts", "Vehicle", "fly", "instance_links"]
